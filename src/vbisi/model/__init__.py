"""The forward model: parameters, vehicle, bridge, road, time integration, the coupled simulation."""
