"""The paper's vehicle on a drive cycle: headline numbers, a netCDF file, a figure.

    python examples/paper_vehicle.py            # NEDC
    python examples/paper_vehicle.py UDDS       # any cycle name or CSV path

Writes paper_vehicle.nc and paper_vehicle.png in the current folder.
"""

import sys

import fchv_dae as fd
from fchv_dae.core import save_netcdf

cycle = fd.cycles.get(sys.argv[1] if len(sys.argv) > 1 else "NEDC")
vehicle = fd.vehicles.paper_fchv()  # Xuan, Kim & Kim (2011), Tables 1-3

ds = fd.simulate(vehicle, cycle)  # an xarray.Dataset: every variable over time

print(f"{cycle.name}: {cycle.duration:.0f} s, {ds.attrs['distance_km']:.2f} km")
print(f"  hydrogen      {ds.attrs['h2_consumed_g']:.2f} g "
      f"({ds.attrs['h2_g_per_100km']:.0f} g/100 km)")
print(f"  battery SOC   {ds.attrs['soc_initial']:.3f} -> {ds.attrs['soc_final']:.3f}")
print(f"  trace RMSE    {ds.attrs['trace_rmse_kmh']:.2g} km/h")
print(f"  peak FC power {float(ds['p_fc'].max()) / 1e3:.1f} kW")

save_netcdf(ds, "paper_vehicle.nc")  # CF-1.8 netCDF, opens in xarray, ncdump, Panoply
fd.plot(ds, path="paper_vehicle.png")  # returns the matplotlib Figure as well
print("wrote paper_vehicle.nc and paper_vehicle.png")
