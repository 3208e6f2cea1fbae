"""Quickstart: the paper's cube mission flown by the co-simulated quadrotor, from Python.

    python examples/quickstart.py [OUT_FOLDER]

Runs the shipped `quad_cube` scenario for 4 s with one motor parameter changed on every
motor, prints the summary's numbers and draws the height and a rotor speed with their units
(docs/python.md walks through the API).
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import cosim  # noqa: E402

out = Path(sys.argv[1] if len(sys.argv) > 1 else "quickstart_out")
out.mkdir(parents=True, exist_ok=True)

result = cosim.simulate("quad_cube", stop_time=4.0, set={"motor_*.R_e": 0.12})
m = result.metrics
print(f"{len(result)} rows, t = {result.time[0]:g} .. {result.time[-1]:g} s")
print(f"tracking error RMS {m['tracking_error_rms_m']:.4f} m, max "
      f"{m['tracking_error_max_m']:.4f} m (flown body position against the planner's reference)")
print(f"body z at the end: {result['body.z'][-1]:.4f} {result.signals['body.z']}")

fig = result.plot("body.z", "motor_1.omega")
fig.savefig(out / "body_z.png", dpi=80)
result.save(out / "run")  # the same folder `cosim run` writes; `cosim report` reads it
print(f"wrote {out / 'body_z.png'} and {out / 'run'}")
