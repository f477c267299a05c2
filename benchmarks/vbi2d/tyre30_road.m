% VBI-2D (D. Cantero, NTNU, GPL-3.0; run unmodified as a tool) on the class A road of issue 27:
% VBI-2D's shipped tyre-damped Vehicle_2 on the paper's 30 m beam, 12 m/s, rand/randn seed 7
% (the road of tests/data/vbi2d_runs/tyre30_isoA_1k.csv.gz), at NSUB solver steps per step of
% that file's 1 ms grid; writes every NSUB-th sample (the 1 ms grid exactly, so that runs at
% different NSUB can be Richardson-extrapolated sample by sample) and VBI-2D's 1 cm road profile.
%
% Run (from anywhere; VBI2D = a VBI-2D checkout of commit 1d36c83, SHIM = the folder with the
% team's fields.m and round.m (Octave stand-ins for MATLAB's fields and round(x, n)), default
% this script's folder; OUTDIR default pwd):
%   for n in 1 20 40 80; do NSUB=$n VBI2D=DIR octave-cli --no-gui -q tyre30_road.m; done
% Writes OUTDIR/tyre30_isoA_nsubN.csv (columns as run_case.m's) and OUTDIR/tyre30_isoA_profile.csv.
% Cost (CPU time of one core): NSUB = 10 131 s, 20 264 s, 40 633 s, 80 1704 s (3.5 GB resident).
VBI_ROOT = getenv('VBI2D');
SHIM = getenv('SHIM'); if isempty(SHIM), SHIM = fileparts(mfilename('fullpath')); end
OUTDIR = getenv('OUTDIR'); if isempty(OUTDIR), OUTDIR = pwd(); end
NSUB = str2double(getenv('NSUB')); if isnan(NSUB), NSUB = 1; end
RSEED = 7; LB = 30; RHO = 1.8e4; EE = 5.5e10; DAMP = 2;
MB = 10000; IB = 20000; KS = [1, 1]*1e6; CS = [1, 1]*1e4; MG = [1, 1]*1000; KT = [1, 1]*1e6;
CT = [1, 1]*1e4; DJ = [-2, 2]; X0 = -15; VEL = 12;
% VBI-2D's grid is linspace(0, t_end, ceil(SPS*t_end) + 1): at 1000 steps/s N1 steps; a step
% count of exactly NSUB*N1 nests the 1 ms grid in the fine one (SPS a half step below it).
t_end = (LB - X0 + sum(abs(DJ)))/VEL;
N1 = ceil(1000*t_end);
SPS = (NSUB*N1 - 0.5)/t_end;
addpath(fullfile(VBI_ROOT, 'Functions'));
addpath(SHIM);
HERE = pwd();
cd(VBI_ROOT);
rand('seed', RSEED); randn('seed', RSEED);
Beam = struct(); Veh = struct(); Calc = struct();
Beam.Prop.type = 0; Beam.Prop.Lb = LB; Beam.Prop.rho = RHO; Beam.Prop.E = EE; Beam.Prop.I = 1;
Beam.Prop.A = 1; Beam.Prop.damp_per = DAMP;
Beam.BC.loc = [0, LB]; Beam.BC.vert_stiff = [Inf, Inf]; Beam.BC.rot_stiff = [0, 0];
Beam.Mesh.Ele.num = 40;
Veh(1).Model.type = 'Vehicle_2';
Veh(1).Prop.mBi = MB; Veh(1).Prop.IBi = IB; Veh(1).Prop.kSj = KS; Veh(1).Prop.cSj = CS;
Veh(1).Prop.mGj = MG; Veh(1).Prop.kTk = KT; Veh(1).Prop.cTk = CT; Veh(1).Prop.dj = DJ;
Veh(1).Pos.x0 = X0; Veh(1).Pos.vel = VEL;
Calc.Profile.type = 2; Calc.Profile.Info.class = 'A';
Calc.Solver.t_steps_per_second = SPS;
Calc.Opt.verbose = 0;
tic; A02_Calculations; wall = toc;
t = Calc.Solver.t(:);
if numel(t) ~= NSUB*N1 + 1, error('grid: %d steps, wanted %d', numel(t) - 1, NSUB*N1); end
U = Sol.Veh(1).U; A = Sol.Veh(1).A;
zs1 = U(1,:) + DJ(1)*U(2,:); zs2 = U(1,:) + DJ(2)*U(2,:);
as1 = A(1,:) + DJ(1)*A(2,:); as2 = A(1,:) + DJ(2)*A(2,:);
Fb = Sol.Veh(1).Under.onBeamF;
xw = Veh(1).Pos.wheels_x;
h = [interp1(Calc.Profile.x, Calc.Profile.h, xw(1,:)); interp1(Calc.Profile.x, Calc.Profile.h, xw(2,:))];
n = numel(t);
wmid = zeros(1, n); amid = zeros(1, n);
i0 = Calc.Solver.t0_ind_beam; i1 = Calc.Solver.t_end_ind_beam;
F = nan(2, n); F(:, i0:i0+size(Fb,2)-1) = Fb;
wmid(i0:i1) = Sol.Beam.U.value_DOFt(2*21-1, :);
amid(i0:i1) = Sol.Beam.A.value_DOFt(2*21-1, :);
M = [t, xw(1,:)', xw(2,:)', U(3,:)', U(4,:)', zs1', zs2', A(3,:)', A(4,:)', as1', as2', F(1,:)', F(2,:)', h(1,:)', h(2,:)', wmid', amid'];
M = M(1:NSUB:end, :);
fid = fopen(fullfile(OUTDIR, sprintf('tyre30_isoA_nsub%d.csv', NSUB)), 'w');
fprintf(fid, 't_s,x1_front_m,x2_rear_m,zu1_m,zu2_m,zs1_m,zs2_m,zu1_acc_m_s2,zu2_acc_m_s2,zs1_acc_m_s2,zs2_acc_m_s2,F1_N,F2_N,h1_m,h2_m,w_mid_m,a_mid_m_s2\n');
fprintf(fid, [repmat('%.9e,', 1, 16), '%.9e\n'], M');
fclose(fid);
% The road under the wheels' whole path: VBI-2D's 1 cm knots, linear between them.
keep = Calc.Profile.x >= min(xw(:)) - 0.02 & Calc.Profile.x <= max(xw(:)) + 0.02;
fid = fopen(fullfile(OUTDIR, 'tyre30_isoA_profile.csv'), 'w');
fprintf(fid, 'x_m,h_m\n');
fprintf(fid, '%.6f,%.9e\n', [Calc.Profile.x(keep); Calc.Profile.h(keep)]);
fclose(fid);
printf('NSUB %d: %d steps, SPS %.6f, dt %.9e s, %.0f s\n', NSUB, n - 1, SPS, Calc.Solver.dt, wall);
printf('beam f: %s\n', mat2str(Beam.Modal.f(1:3)', 7));
printf('veh f: %s\n', mat2str(Veh(1).Modal.f(:)', 7));
cd(HERE);
