# %% [markdown]
# # ct-pin quickstart
#
# Load a scenario, fly it, read the run back as an `xarray.Dataset` and a pandas DataFrame,
# plot from the Dataset, and (in Jupyter) watch the replay inline.
#
# The file is a notebook in the "percent" format: each `# %%` starts a cell. Run it as a
# script (`python examples/quickstart.py`), cell by cell in VS Code or Spyder, or open it as a
# notebook with jupytext (`jupytext --to notebook examples/quickstart.py`). Outside Jupyter the
# figure is saved to a file and the replay is skipped. `tests/test_quickstart.py` runs it cell
# by cell with a short flight.
#
# Environment: `CT_PIN_QUICKSTART_DURATION` (simulated seconds, default 10) and
# `CT_PIN_QUICKSTART_OUT` (the folder for the run directory, default `runs/`).

# %%
import os
import time
from pathlib import Path

import ct_pin


def _repository() -> Path:
    """The checkout holding ``configs/`` (this file's, or the working directory's, ancestor)."""
    start = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
    for folder in (start, *start.parents):
        if (folder / "configs" / "paper_triangle_tuned.yaml").is_file():
            return folder
    raise FileNotFoundError("run this from a ct-pin checkout (configs/ not found)")


def _in_jupyter() -> bool:
    """True in a Jupyter kernel (where meshcat's viewer can be shown inline)."""
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    shell = get_ipython()
    return shell is not None and type(shell).__name__ == "ZMQInteractiveShell"


REPO = _repository()
DURATION = float(os.environ.get("CT_PIN_QUICKSTART_DURATION", "10"))
OUT_ROOT = Path(os.environ.get("CT_PIN_QUICKSTART_OUT", REPO / "runs"))
IN_JUPYTER = _in_jupyter()

# %% [markdown]
# ## 1. Load a scenario
#
# The tuned preset of the paper's triangle: three drones carry a payload with an offset CG to
# the goal (1, 1, 1) m. Any field can be overridden by its dotted name.

# %%
sc = ct_pin.load_scenario(REPO / "configs" / "paper_triangle_tuned.yaml", {"duration": DURATION})
print(sc.name, "-", len(sc.faults), "faults,", sc.allocator.type, "allocation,", sc.duration, "s")

# %% [markdown]
# ## 2. Fly it
#
# The run directory gets `config.yaml`, `summary.json` and `log.npz` (`docs/log-format.md`).

# %%
out_dir = OUT_ROOT / f"quickstart-{time.strftime('%Y%m%d-%H%M%S')}"
result = ct_pin.run(sc, out_dir=out_dir)
summary = result.summary
print(summary["exit_status"], f"final error {summary['final_position_error_m']:.3f} m")

# %% [markdown]
# ## 3. The log as a Dataset
#
# Named dimensions (`time`, `drone`, `axis`, `component`, ...), component names as
# coordinates and units as attributes.

# %%
run = ct_pin.load_run(result.out_dir or out_dir)
ds = run.dataset
print(ds)
print("ft_meas:", ds.ft_meas.dims, ds.ft_meas.attrs["units"], ds.ft_meas.attrs["frame"])

# %% [markdown]
# ## 4. Plot from the Dataset
#
# The payload's position per axis against the goal, and each drone's measured vertical contact
# force against the allocated one.

# %%
import matplotlib

if not IN_JUPYTER:
    matplotlib.use("Agg")  # no window: the figure goes to a file
import matplotlib.pyplot as plt

fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True, layout="constrained")
for ax, axis in zip(axes[:3], ("x", "y", "z"), strict=True):
    ds.position.sel(axis=axis).plot(ax=ax, label="payload")
    ax.axhline(float(ds.goal.sel(axis=axis)), color="k", linestyle="--", label="goal")
    ax.set_title("")
    ax.set_xlabel("")
    ax.set_ylabel(f"{axis} [{ds.position.attrs['units']}]")
axes[0].legend(loc="lower right")
for drone in ds.drone.values:
    fz = ds.ft_meas.sel(drone=drone, component="fz")
    (line,) = axes[3].plot(ds.time, fz, label=f"drone {drone} measured")
    desired = ds.ft_des.sel(drone=drone, component="fz")
    axes[3].plot(ds.time, desired, color=line.get_color(), linestyle=":")
axes[3].set_ylabel("contact fz [N]")
axes[3].set_xlabel("time [s]")
axes[3].legend(loc="upper right", fontsize="small", title="dotted: allocated")
figure_path = run.path / "quickstart.png"
fig.savefig(figure_path, dpi=120)
print("figure:", figure_path)
if IN_JUPYTER:
    plt.show()
else:
    plt.close(fig)

# %% [markdown]
# ## 5. A tidy DataFrame
#
# One row per value: `time`, `variable`, `drone`, `component`, `value`, `unit`. The same
# table is what `ct-pin export RUN_DIR --csv` (or `--parquet`) writes.

# %%
df = run.frame()
fz = df[(df.variable == "ft_true") & (df.component == "fz")]
print(fz.groupby("drone", observed=True)["value"].mean().rename("mean true fz [N]"))

# %% [markdown]
# ## 6. The replay, inline
#
# In Jupyter, meshcat's viewer shows the recorded flight in the cell (play and time controls
# at the top right). Elsewhere: `ct-pin replay RUN_DIR`, or `--html FILE` for an offline page.

# %%
if IN_JUPYTER:
    from IPython.display import display

    from ct_pin.viz.replay import build_replay, load_replay_run
    from ct_pin.viz.scene import start_server

    vis = start_server()  # meshcat's server, on 127.0.0.1, until the kernel stops
    vis.set_animation(build_replay([load_replay_run(run.path)], vis), play=True, repetitions=1)
    display(vis.jupyter_cell())
else:
    print(f"replay: ct-pin replay {run.path}")
