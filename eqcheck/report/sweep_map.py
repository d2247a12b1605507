"""The sweep's map (`plots.plot_map`) drawn by a child process that starts before the sweep.

matplotlib takes ~0.4 s to import and the map ~0.5 s to draw: on the critical path of `eqcheck sweep`
that is as long as the sweep of 2e6 poses itself. `MapChild` starts ``python -m eqcheck.report.sweep_map``
first; the child imports matplotlib while the parent sweeps, then waits on stdin for what to draw:
one .npz of `plots.MapData` arrays and the options (numbers and text only, read with
``allow_pickle=False``). It writes the PNG as `plot_map` does (atomically) and prints one JSON line,
``{"written": PATH}``, or ``{"error": TEXT}``. The parent verifies the worst poses in MuJoCo
meanwhile; `MapChild.finish` waits for the child and, when it failed or could not start, draws
in-process, so that a user sees the error `plot_map` raises (an unwritable directory, a full disk).
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from pathlib import Path

__all__ = ["MapChild"]

TIMEOUT = 300.0  # s: the longest a map may take before it is drawn in-process instead


class MapChild:
    """A map-drawing child process, started now (`start`), given its map later (`draw`), waited for (`finish`).
    Every method is safe to call in any state; `finish` or `cancel` must be called on every path."""

    def __init__(self, proc):
        self.proc = proc
        self.sent = None  # (MapData, path, options) once drawn

    @classmethod
    def start(cls) -> MapChild:
        """Start the child (it imports matplotlib right away). Never raises: a child that cannot start draws
        nothing, and `finish` draws in-process."""
        env = dict(os.environ)
        env.setdefault("MPLBACKEND", "Agg")
        env.setdefault("OPENBLAS_NUM_THREADS", "1")  # it draws: OpenBLAS's threads would only cost it (~0.08 s)
        try:
            proc = subprocess.Popen([sys.executable, "-P", "-m", "eqcheck.report.sweep_map"], env=env,
                                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        except OSError:
            proc = None
        return cls(proc)

    def draw(self, result, path, **options) -> None:
        """Hand the child the map of ``result`` (a `SweepResult` or `MapData`) to write to ``path``; ``options``:
        `plot_map`'s (angle_unit, length_unit, title)."""
        from eqcheck.report.plots import MapData

        data = result if isinstance(result, MapData) else MapData.of(result)
        self.sent = (data, Path(path), options)
        if self.proc is None:
            return
        import numpy as np

        buf = io.BytesIO()
        np.savez(buf, **data.to_arrays(), option_path=np.array(str(Path(path).resolve())),
                 option_json=np.array(json.dumps(options)))
        try:
            self.proc.stdin.write(buf.getvalue())
            self.proc.stdin.close()
        except (OSError, ValueError):  # it is gone: finish() draws in-process
            pass
        self.proc.stdin = None

    def finish(self) -> Path | None:
        """Wait for the child; the path written (drawn in-process if the child did not), None if nothing was
        given to draw."""
        said = self._wait()
        if self.sent is None:
            return None
        data, path, options = self.sent
        if said.get("written"):
            return Path(said["written"])
        from eqcheck.report.plots import plot_map

        return plot_map(data, path, **options)

    def cancel(self) -> None:
        """Nothing to draw after all (an error, or bad input found after `start`): a child given nothing is
        stopped at once (it may still be importing matplotlib: nothing of it is worth waiting for); one given a
        map is waited for (its PNG appears only when complete)."""
        if self.sent is None and self.proc is not None:
            proc, self.proc = self.proc, None
            try:
                proc.kill()
            except OSError:
                pass
            for pipe in (proc.stdin, proc.stdout, proc.stderr):
                if pipe is not None:
                    try:
                        pipe.close()
                    except OSError:
                        pass
            proc.wait()
            return
        self._wait()

    def _wait(self) -> dict:
        proc, self.proc = self.proc, None
        if proc is None:
            return {}
        try:
            if proc.stdin is not None:
                proc.stdin.close()
                proc.stdin = None
            out, _ = proc.communicate(timeout=TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            return {}
        except (OSError, ValueError):
            return {}
        for line in reversed(out.decode(errors="replace").splitlines()):
            if line.startswith("{"):
                try:
                    return json.loads(line)
                except json.JSONDecodeError:
                    break
        return {}


def _warm_up() -> None:
    """Draw a throwaway axes with a text while the parent sweeps: matplotlib finds and loads its font (and builds
    its text and tick machinery) at the first text drawn, ~0.2 s that would otherwise come after the sweep, on
    the command's critical path (the map itself then takes ~0.35 instead of ~0.52 s)."""
    import matplotlib

    from eqcheck.report.plots import TEXT_HINTING, new_figure

    with matplotlib.rc_context({"text.hinting": TEXT_HINTING}):  # as `plot_map` draws
        fig = new_figure(120, 90, layout=None)
        fig.add_axes((0.3, 0.3, 0.6, 0.6)).set_title("warm-up", fontsize=9)
        fig.canvas.draw()


def _child() -> int:
    import gc

    gc.disable()  # a short-lived process: matplotlib's many objects would be scanned again and again, for nothing
    import matplotlib

    matplotlib.use("Agg")
    import numpy as np

    from eqcheck.report.plots import MapData, plot_map  # matplotlib's Figure and Agg canvas come with these

    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401
    from matplotlib.figure import Figure  # noqa: F401

    try:
        _warm_up()
    except Exception:  # only time is at stake: the map is drawn all the same
        pass
    raw = sys.stdin.buffer.read()
    if not raw:  # the parent had nothing to draw
        return 0
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as a:
            data = MapData.from_arrays(a)
            path = str(a["option_path"])
            options = json.loads(str(a["option_json"]))
        written = plot_map(data, path, **options)
        print(json.dumps({"written": str(written)}))
        return 0
    except Exception as e:  # the parent draws again, in-process, and raises it
        print(json.dumps({"error": f"{type(e).__name__}: {' '.join(str(e).split())}"[:300]}))
        return 1


if __name__ == "__main__":
    status = _child()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)  # the PNG is complete and its line sent: no interpreter teardown on the parent's path
