"""Progress displays: a tqdm bar on a terminal, a plain log line every few seconds otherwise
(a bar's carriage returns would pile up on one line of a redirected log)."""

from __future__ import annotations

import sys
import time

# Seconds between the plain lines written when the output is not a terminal.
LOG_INTERVAL = 10.0


class Progress:
    """Progress towards ``total`` (in ``unit``), shown as ``description``.

    ``update(amount)`` adds to the position, ``set(position)`` moves it; both take
    ``postfix`` items shown after the bar. ``finish()`` says the work is done: a ``total``
    that was only an upper bound (a search that may stop early) becomes the count reached, so
    the display ends at 100 %. A context manager; ``disable`` shows nothing.
    """

    def __init__(
        self,
        total: float,
        description: str,
        unit: str,
        disable: bool = False,
        stream=None,
        interval: float = LOG_INTERVAL,
    ):
        self.total = total
        self.description = description
        self.unit = unit
        self.stream = sys.stderr if stream is None else stream
        self.interval = interval
        self.position = 0.0
        self.postfix: dict = {}
        self.started = time.perf_counter()
        self._last_line = -float("inf")
        self._bar = None
        self._disabled = disable
        if not disable and self.stream.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=description, unit=unit, file=self.stream)

    def update(self, amount: float = 1, **postfix) -> None:
        self.set(self.position + amount, **postfix)

    def set(self, position: float, **postfix) -> None:
        if self._disabled:
            return
        self.postfix.update(postfix)
        if self._bar is not None:
            self._bar.update(min(position, self.total) - self._bar.n)
            if postfix:
                self._bar.set_postfix(self.postfix, refresh=False)
        self.position = position
        if self._bar is None and time.perf_counter() - self._last_line >= self.interval:
            self._write_line()

    def finish(self) -> None:
        if self._disabled:
            return
        self.total = self.position
        if self._bar is not None:
            self._bar.total = self.position
            self._bar.update(self.position - self._bar.n)

    def _write_line(self) -> None:
        self._last_line = time.perf_counter()
        elapsed = self._last_line - self.started
        share = f" ({self.position / self.total:.0%})" if self.total else ""
        details = "".join(f", {key} {value}" for key, value in self.postfix.items())
        print(
            f"{self.description}: {self.position:.0f} of {self.total:.0f} {self.unit}{share}, {elapsed:.0f} s{details}",
            file=self.stream,
            flush=True,
        )

    def close(self) -> None:
        if self._disabled:
            return
        if self._bar is not None:
            self._bar.close()
        else:
            self._write_line()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def training_callback(total_timesteps: int, max_seconds: float | None, latest: dict, disable: bool = False):
    """An SB3 callback showing training against its budget: elapsed / limit when time-limited
    (else env steps / total), with env steps done, env steps per second and ``latest`` (the
    learning curve's newest point, filled in by its callback)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class TrainingProgress(BaseCallback):
        def _on_training_start(self) -> None:
            if max_seconds is not None:
                self.display = Progress(max_seconds, "training PPO", "s", disable=disable)
            else:
                self.display = Progress(total_timesteps, "training PPO", "steps", disable=disable)
            self.started = time.perf_counter()
            self.next_refresh = 0.0

        def _show(self) -> None:
            elapsed = time.perf_counter() - self.started
            postfix = {
                "steps": f"{self.num_timesteps:,}",
                "steps/s": f"{self.num_timesteps / max(elapsed, 1e-9):,.0f}",
            }
            if "nominal_iae" in latest:
                postfix["eval IAE"] = f"{latest['nominal_iae']:.3f}"
            self.display.set(elapsed if max_seconds is not None else self.num_timesteps, **postfix)

        def _on_step(self) -> bool:
            if time.perf_counter() - self.started >= self.next_refresh:
                self.next_refresh = time.perf_counter() - self.started + 1.0
                self._show()
            return True

        def _on_training_end(self) -> None:
            self._show()
            self.display.close()

    return TrainingProgress()
