"""Figures of a vehicle simulation (matplotlib, Agg backend)."""

from __future__ import annotations

import numpy as np

from .files import atomic_write


def plot_simulation(ds, path) -> None:
    """Speed trace, AP, mode timeline, power split, SOC and cumulative hydrogen.

    The file is written atomically (temporary file, then rename).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = ds.time.values
    fig, ax = plt.subplots(6, 1, figsize=(10, 14), sharex=True)
    ax[0].plot(t, ds["speed_ref"] * 3.6, "k--", lw=1, label="schedule")
    ax[0].plot(t, ds["speed"] * 3.6, "C0", lw=1.2, label="vehicle")
    ax[0].set_ylabel("speed [km/h]")
    ax[0].legend(loc="upper left")
    ax[1].plot(t, ds["ap"], "C1")
    ax[1].axhline(0, color="0.6", lw=0.8)
    ax[1].set_ylabel("AP [-]")
    ax[2].step(t, ds["mode"], where="post", color="C2")
    flags = ds["mode"].attrs
    if "flag_values" in flags:  # the controller's own mode names
        ax[2].set_yticks([int(v) for v in np.atleast_1d(flags["flag_values"])],
                         str(flags["flag_meanings"]).split())
    ax[2].set_ylabel("mode")
    ax[3].plot(t, ds["p_fc"] / 1e3, label="FC stack")
    ax[3].plot(t, ds["p_batt"] / 1e3, label="battery")
    ax[3].plot(t, ds["p_motor"] / 1e3, label="motor (electrical)")
    ax[3].set_ylabel("power [kW]")
    ax[3].legend(loc="upper left", ncol=3)
    ax[4].plot(t, ds["soc"] * 100, "C4")
    ax[4].set_ylabel("SOC [%]")
    ax[5].plot(t, ds["h2_mass"] * 1e3, "C5")
    ax[5].set_ylabel("H$_2$ consumed [g]")
    ax[5].set_xlabel("time [s]")
    a = ds.attrs
    fig.suptitle(f"{a.get('vehicle', '')} on {a.get('cycle', '')}: "
                 f"{a.get('h2_g_per_100km', np.nan):.1f} g H2/100 km, "
                 f"SOC {a.get('soc_initial', np.nan):.3f} -> {a.get('soc_final', np.nan):.3f}")
    fig.tight_layout()
    save_figure(fig, path, dpi=100)
    plt.close(fig)


def save_figure(fig, path, **kwargs) -> None:
    """``fig.savefig`` through a temporary file in the same folder, then a rename:
    an interrupted write never leaves a truncated image under ``path``."""
    atomic_write(path, lambda tmp: fig.savefig(tmp, **kwargs))
