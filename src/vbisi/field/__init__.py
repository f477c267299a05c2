"""Raw field data -> runs: rotation, clocks, GPS -> axle positions (paper Sec. 6.2).

A field session is what a data logger gives: one tri-axial accelerometer per role (vehicle body
above each axle, each axle), each in its own tilted axes, at its own rate and start time, and a
GPS track, all on one shared clock (GPS time). This package turns such a session into runs that
:class:`vbisi.inverse.objective.Measurement` accepts (uniform time, axle positions, four vertical
accelerations); the other way, raw logs of simulated crossings for testing, is
:mod:`vbisi.synth` (:func:`vbisi.synth.synthesize_raw`).

Pure core: NumPy arrays and frozen dataclasses in SI units (s, m, m/s^2; latitude and longitude
in degrees WGS84); no file access, printing or plotting. Files are read and written by
:mod:`vbisi.io.sessions`.

Processing chain (:func:`preprocess`)
-------------------------------------
1. **Clocks.** Each sensor's time stamps must increase strictly without gaps (a step of more
   than :data:`MAX_GAP_FACTOR` times the median step is a gap). All sensors are resampled onto
   one common clock at ``rate`` (Hz) over the span they all cover, starting at a multiple of
   ``1 / rate``: zero-phase Butterworth anti-alias low-pass (order 8, at ``0.4 rate``) when the
   sensor is faster than ``rate``, then a cubic interpolating spline (:func:`resample`).
2. **GPS -> distance.** Latitude and longitude (WGS84 ellipsoid) are projected onto the local
   east-north-up tangent plane at the bridge entrance (:func:`geodetic_to_enu`, exact
   ellipsoidal ECEF differences rotated into ENU). The along-track distance of the antenna is
   the projection onto the bridge axis (entrance -> exit), the cross-track distance the signed
   offset from it; the approach within the lead distance is assumed straight and collinear
   with the bridge (the cross-track residual is reported). Tangent-plane error at 1 km from
   the entrance: about (d/R)^2 relative, below 1 mm.
3. **Smoothing** (:func:`fit_track`): a penalised least-squares fit of the antenna's
   along-track position on a fine grid (step 0.02 s) to the fixes, to the GPS speed (where
   given, as a derivative observation) and to a white-acceleration prior (penalty
   ``integral a^2 dt / q``: the maximum a posteriori path of a constant-velocity Kalman model,
   i.e. what its RTS smoother gives, solved as one sparse system). The noise levels are
   estimated from the residuals (two passes). After step 5 the accelerometers' longitudinal
   axis (each sensor's principal horizontal direction while moving, scaled and signed against
   the GPS velocity: :func:`longitudinal_acceleration`, ``longitudinal``) becomes the prior's
   mean, ``integral (s'' - a)^2 dt / q_a`` with the smaller density
   :data:`~vbisi.field.track.LONGITUDINAL_ERROR_PSD`: the GPS speed's white error is smoothed
   over seconds.
4. **Stationary segment** (:func:`detect_stationary`), unless given: the longest stretch of
   at least 2 s where every sensor's rolling standard deviation of ``|a|`` is low (below
   three times its quietest level and below 0.5 m/s^2) and the smoothed GPS speed, averaged
   over the window, is below 0.3 m/s.
5. **Tilt** (:func:`tilt_rotation`): per sensor the rotation that maps the mean specific force
   in the stationary segment to ``(0, 0, g)`` (minimal rotation,
   :meth:`scipy.spatial.transform.Rotation.align_vectors`). The vertical acceleration is the
   rotated z component minus that mean's magnitude (gravity removal, which also absorbs the
   sensor's z bias); optionally each run's mean is removed as well (the paper's "average
   zeroing", ``demean``; off by default). The narrow lines present at standstill (an idling
   engine's) are measured there in every sensor's three levelled axes and subtracted from the
   whole record as coherent sinusoids (:func:`fit_lines`, ``engine_lines``; unlike a notch
   this keeps the vehicle's own response at an engine line at the axle-hop frequency), and
   lines can also be notched out (``notch_hz``; none by default).
   **GPS latency** (:func:`gps_latency`, ``gps_latency``): the levelled horizontal
   accelerations, integrated from standstill, are matched to the GPS speed (with the drift a
   constant levelling bias leaves in the velocity as a nuisance); the receiver's delay is
   taken out of the fix times (where it exceeds twice its standard error) and the track
   fitted again.
6. **Axle delays** (:func:`axle_delays`, ``axle_delay``): in each crossing the rear axle's
   acceleration is the front's delayed by the time the vehicle takes to cover the wheelbase;
   both are resampled onto the distance the track covers (so that a speed change within a
   window does not warp one against the other), band-passed there above the axle hop, and
   correlated in 0.25 s windows, each delay with a standard deviation from its correlation
   peak; the track is fitted again with ``s(t + tau) - s(t) = D`` as observations, and the
   delays are measured again along it (three times in all; the crossings of step 7 are found
   with the GPS-only track first, then again). Each window's correlation peak is tested against
   the peaks of the same correlation with the rear signal circularly shifted (surrogates: the
   same spectra and noise, no delay) at a 1 % false alarm, and a crossing's delays are kept only
   where at least three independent significant windows agree on one lag
   (:class:`~vbisi.field.track.DelayTest`); where they do not (a road with little content in
   the band at the driving speed) the crossing's positions come from the GPS and the
   longitudinal axis alone, and ``run.json`` and the printed summary say so. GPS speed alone
   leaves centimetres of error in the distance covered between the two axles' passages of one
   point, which misaligns the two road estimates that identification compares.
7. **Crossings** (:func:`detect_crossings`): each stretch of continuous motion (speed above
   ``min_speed``) in which the front axle passes the entrance and the rear axle the exit, in
   either direction, cut from the front axle at ``-lead`` to the rear axle at
   ``length + lead`` (clipped to the stretch). Axle positions from the antenna:
   ``x1 = xi - gps_offset`` (antenna ahead of the front axle), ``x2 = x1 - D``, with ``xi`` the
   along-track distance from the entrance in the direction of travel (``length - s`` for a
   crossing from the exit side).

Modules
-------
- :mod:`vbisi.field.geodesy`: WGS84 geodetic <-> ECEF <-> east-north-up.
- :mod:`vbisi.field.logs`: the session's data containers (sensor, GPS and bridge logs, bridge
  site, vehicle specification, preprocessing options, synthesis truth, raw session).
- :mod:`vbisi.field.clock`: common clock and resampling.
- :mod:`vbisi.field.engine_lines`: engine lines measured at standstill.
- :mod:`vbisi.field.stationary`: stationary segment detection and tilt.
- :mod:`vbisi.field.track`: GPS track fit, longitudinal acceleration, axle delays and their
  significance, axle positions.
- :mod:`vbisi.field.crossings`: crossing detection and the preprocessing pipeline.
- :mod:`vbisi.field.no_crossing`: why a session gave no crossing (the hints ``preprocess`` gives).
- :mod:`vbisi.field.modal`: the bridge's operational modal analysis from accelerations measured
  on it (spectral peak and half-power damping, one record's segments and estimators, records
  combined; docs/modal.md).
- :mod:`vbisi.field.estimators`: its parametric estimators (covariance-driven SSI with a
  stabilisation diagram, the free-decay least-squares fit).

Re-exported from lower layers: :func:`coupled_frequencies` and :func:`vehicle_frequency_shift`
(:mod:`vbisi.model.coupled_modes`, the bridge's frequencies with a vehicle parked on it). The
synthesis (a simulated crossing -> raw logs, :func:`vbisi.synth.synthesize_raw`) is
:mod:`vbisi.synth`, a layer above.
"""

from __future__ import annotations

from vbisi.field.clock import common_clock, mask_runs, resample, rolling_std
from vbisi.field.crossings import (
    CrossingWindow,
    FieldRun,
    PreprocessResult,
    detect_crossings,
    preprocess,
)
from vbisi.field.engine_lines import Lines, fit_lines
from vbisi.field.estimators import (
    ModalEstimate,
    SSIResult,
    StabilisationDiagram,
    analyse_free_decay,
    free_decay_fit,
    significant_modes,
    spectral_peak,
    ssi_cov,
    ssi_hankel,
)
from vbisi.field.geodesy import (
    WGS84_A,
    WGS84_E2,
    WGS84_F,
    ecef_to_geodetic,
    enu_to_geodetic,
    geodetic_to_ecef,
    geodetic_to_enu,
)
from vbisi.field.logs import (
    GPS_GAP_FACTOR,
    MAX_GAP_FACTOR,
    ROLES,
    BridgeLog,
    BridgeSite,
    GpsLog,
    PreprocessOptions,
    RawSession,
    SensorLog,
    SynthesisTruth,
    VehicleSpec,
    check_clock,
    check_rate,
)
from vbisi.field.modal import (
    BridgeFrequency,
    BridgeModalSummary,
    BridgeRecordAnalysis,
    CombinedEstimate,
    analyse_bridge_record,
    bridge_frequency,
    combine_estimates,
    combine_records,
    free_vibration_segment,
)
from vbisi.field.stationary import detect_stationary, tilt_angles, tilt_rotation
from vbisi.field.track import (
    AxleDelays,
    DelayTest,
    Latency,
    TrackFit,
    axle_delays,
    axle_positions,
    fit_track,
    gps_latency,
    longitudinal_acceleration,
)
from vbisi.model.coupled_modes import coupled_frequencies, vehicle_frequency_shift
from vbisi.model.params import CHANNELS

__all__ = [
    "CHANNELS",
    "GPS_GAP_FACTOR",
    "MAX_GAP_FACTOR",
    "ROLES",
    "WGS84_A",
    "WGS84_E2",
    "WGS84_F",
    "AxleDelays",
    "BridgeFrequency",
    "BridgeLog",
    "BridgeModalSummary",
    "BridgeRecordAnalysis",
    "BridgeSite",
    "CombinedEstimate",
    "CrossingWindow",
    "DelayTest",
    "FieldRun",
    "GpsLog",
    "Latency",
    "Lines",
    "ModalEstimate",
    "PreprocessOptions",
    "PreprocessResult",
    "RawSession",
    "SSIResult",
    "SensorLog",
    "StabilisationDiagram",
    "SynthesisTruth",
    "TrackFit",
    "VehicleSpec",
    "analyse_bridge_record",
    "analyse_free_decay",
    "axle_delays",
    "axle_positions",
    "bridge_frequency",
    "check_clock",
    "check_rate",
    "combine_estimates",
    "combine_records",
    "common_clock",
    "coupled_frequencies",
    "detect_crossings",
    "detect_stationary",
    "ecef_to_geodetic",
    "enu_to_geodetic",
    "fit_lines",
    "fit_track",
    "free_decay_fit",
    "free_vibration_segment",
    "geodetic_to_ecef",
    "geodetic_to_enu",
    "gps_latency",
    "longitudinal_acceleration",
    "mask_runs",
    "preprocess",
    "resample",
    "rolling_std",
    "significant_modes",
    "spectral_peak",
    "ssi_cov",
    "ssi_hankel",
    "tilt_angles",
    "tilt_rotation",
    "vehicle_frequency_shift",
]
