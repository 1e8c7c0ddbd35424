"""How a human expert's answer comes in: one seam (:class:`ExpertInput`) for a person and for a
script.

At a junction :class:`~cathlog.control.human.HumanExpert` builds a :class:`Prompt` (the
numbered candidate poses, the frame, the junction, the annotated view it wrote) and asks its
input for a :class:`Choice`. Two inputs answer through the same path:

* :class:`TerminalInput`: a person. On a terminal one keystroke chooses (``1``-``9`` a
  candidate, ``s`` skip, ``t`` then a typed pose line); on a pipe or a text stream one line
  per answer (``N``, ``D COL ROW [PUSH_MM]``, ``D``, ``s``), as ``cathlog record --expert
  human`` always read. Ctrl-C stays Ctrl-C (the terminal is put in cbreak mode, not raw).
* :class:`ScriptedInput`: a stand-in that picks the candidate nearest the scripted oracle's
  pose at the same junction (tests and the comparison against ``--expert oracle``).

``measures_time`` says whether the decision's wall time is data: a person's is recorded,
a script's is recorded as 0 so a scripted run stays a pure function of its seed.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TextIO

import numpy as np

from cathlog.control.expert import OracleExpert
from cathlog.control.pose_source import make_pose_source

WHO_PERSON = "person"
WHO_SCRIPTED = "scripted:nearest-oracle"


@dataclass(frozen=True, eq=False)
class Candidate:
    """One candidate pose: the catheter just before the branch point with the bend at θ."""

    number: int  # 1-based, as shown
    d_px: float  # bend offset D read from its image, px
    tip_px: np.ndarray  # (2,) tip pixel (col, row)
    theta_deg: float  # the bend orientation rendered, deg
    way: str  # the vessel it enters, by the simulator's rule without noise
    side: int  # +1 leans towards the camera, -1 away, 0 either (its mirror enters the same way)
    image: np.ndarray  # (H, W) uint8, its rendered frame (I_expert when picked)
    catheter_px: np.ndarray  # (N, 2) the candidate catheter's polyline, px
    tip_direction: np.ndarray  # (2,) unit distal direction at the tip (x right, y up)

    def to_dict(self) -> dict[str, Any]:
        """The plain values a recording keeps of it (no image)."""
        return {
            "number": self.number,
            "d_px": float(self.d_px),
            "tip_px": [float(v) for v in self.tip_px],
            "theta_deg": float(self.theta_deg),
            "way": self.way,
            "side": int(self.side),
        }


@dataclass(frozen=True, eq=False)
class Prompt:
    """What the expert is shown at one junction."""

    episode: int
    junction: Any  # the control.expert.Junction
    target_vessel: str  # the route's goal (the phantom's target vessel)
    tip_px: np.ndarray  # (2,) the tip now, px
    d_px: float  # the bend offset now, px
    candidates: tuple[Candidate, ...]
    view: Path | None = None  # the annotated view written for the person (None: none)
    env: Any = None  # the env (a scripted input may ask its oracle; a person never sees it)


@dataclass(frozen=True)
class Choice:
    """An answer: a candidate, a typed pose, or skip (the policy acts)."""

    candidate: int = 0  # 1-based candidate number; 0: none
    typed: tuple[float, ...] = ()  # (D,) or (D, col, row) or (D, col, row, push_mm)
    skip: bool = False
    answer: str = ""  # the raw answer, for the record
    meta: dict[str, Any] = field(default_factory=dict)  # input-specific extras


class ExpertInput(Protocol):
    """A candidate list in, a choice out."""

    who: str  # recorded as ExpertCorrection.designated_by
    measures_time: bool  # record the wall time of choose() (a person) or 0 (a script)

    def choose(self, prompt: Prompt) -> Choice: ...

    def ask_side(self, prompt: Prompt) -> int | None:
        """+1 / -1 / 0 for a typed pose whose mirror enters another way; None: no answer."""
        ...


# --- a person ----------------------------------------------------------------------------------


def parse_answer(line: str, n_candidates: int) -> Choice | str:
    """A :class:`Choice` from one typed line, or the message to show when it cannot be read."""
    words = line.split()
    if not words:
        return "empty answer; type 's' to skip"
    if words[0].lower() in ("s", "skip"):
        return Choice(skip=True, answer=line.strip())
    if len(words) == 1 and words[0].isdigit():
        k = int(words[0])
        if not 1 <= k <= n_candidates:
            return f"no candidate {k}; pick 1 to {n_candidates}"
        return Choice(candidate=k, answer=line.strip())
    try:
        values = [float(w) for w in words]
    except ValueError:
        return f"cannot read {line.strip()!r}: expected numbers"
    if not all(math.isfinite(v) for v in values) or len(values) not in (1, 3, 4):
        return f"cannot read {line.strip()!r}: expected N, 'D', 'D COL ROW' or 'D COL ROW PUSH'"
    return Choice(typed=tuple(values), answer=line.strip())


class TerminalInput:
    """A person at a terminal (see the module docstring).

    Args:
        input: the answers (default ``sys.stdin``); a tty gets single keystrokes.
        output: prompts (default ``sys.stdout``).
        max_tries: unreadable answers before the junction is skipped.
        keystrokes: None: single keystrokes exactly when ``input`` is a tty.
    """

    who = WHO_PERSON
    measures_time = True

    def __init__(
        self,
        input: TextIO | None = None,
        output: TextIO | None = None,
        *,
        max_tries: int = 3,
        keystrokes: bool | None = None,
    ):
        self.input = input if input is not None else sys.stdin
        self.output = output if output is not None else sys.stdout
        self.max_tries = max_tries
        if keystrokes is None:
            isatty = getattr(self.input, "isatty", None)
            keystrokes = bool(isatty and isatty())
        self.keystrokes = keystrokes

    def _say(self, text: str) -> None:
        self.output.write(text + "\n")
        self.output.flush()

    @contextlib.contextmanager
    def _cbreak(self):
        """The tty in cbreak mode for one answer (keys typed ahead stay readable; Ctrl-C
        still interrupts); nothing happens on a pipe."""
        if not self.keystrokes:
            yield
            return
        import termios
        import tty

        fd = self.input.fileno()
        old = termios.tcgetattr(fd)
        self._old = old
        try:
            tty.setcbreak(fd)
            yield
        finally:
            termios.tcsetattr(fd, termios.TCSADRAIN, old)

    def _key(self) -> str:
        """One keystroke (inside :meth:`_cbreak`): one byte from the descriptor, as a
        buffered read could wait for more keys."""
        return os.read(self.input.fileno(), 1).decode(errors="replace")

    def _typed_line(self) -> str:
        """A line typed with echo and editing, from inside :meth:`_cbreak`."""
        import termios
        import tty

        fd = self.input.fileno()
        termios.tcsetattr(fd, termios.TCSADRAIN, self._old)
        try:
            return self._line()
        finally:
            tty.setcbreak(fd)

    def _line(self) -> str:
        return self.input.readline()

    def choose(self, prompt: Prompt) -> Choice:
        with self._cbreak():
            return self._choose(prompt)

    def _choose(self, prompt: Prompt) -> Choice:
        n = len(prompt.candidates)
        for _ in range(self.max_tries):
            if self.keystrokes:
                self._say(
                    f"Press 1-{n} to pick a candidate, t to type a pose, s: skip (the policy acts)"
                    + (f" (view: {prompt.view})" if prompt.view else "")
                )
                key = self._key()
                if key.isdigit() or key.lower() == "s":
                    line = key
                elif key.lower() == "t":
                    self._say("type 'D COL ROW [PUSH_MM]' or 'D', then Enter:")
                    line = self._typed_line()
                else:
                    self._say(f"key {key!r}: press 1-{n}, t or s")
                    continue
            else:
                self._say(
                    "Rotate the bend: pick a candidate by number, or enter 'D COL ROW [PUSH_MM]' "
                    "(target D px and tip pixel), 'D' alone (keep the tip), or 's' to skip:"
                )
                line = self._line()
                if not line:  # end of input: nobody is there
                    self._say("no answer: skipping this junction")
                    return Choice(skip=True, answer="")
            answer = parse_answer(line, n)
            if isinstance(answer, str):
                self._say(answer)
                continue
            if answer.skip:
                self._say("skipped: the policy acts")
            return answer
        self._say(f"no valid answer in {self.max_tries} tries: skipping this junction")
        return Choice(skip=True, answer="")

    def ask_side(self, prompt: Prompt) -> int | None:
        with self._cbreak():
            return self._ask_side()

    def _ask_side(self) -> int | None:
        for _ in range(self.max_tries):
            self._say(
                "Seen from the camera both ways look the same here. Does the branch leave "
                "towards the camera (t), away from it (a), or does it not matter (e)?"
            )
            line = self._key() if self.keystrokes else self._line()
            if not line:
                return None
            word = line.strip().lower()[:1]
            if word in ("t", "a", "e"):
                return {"t": 1, "a": -1, "e": 0}[word]
            self._say(f"cannot read {line.strip()!r}: answer t, a or e")
        return None


# --- a script through the same path ------------------------------------------------------------


def nearest_candidate(candidates: tuple[Candidate, ...], target) -> int:
    """The 1-based number of the candidate whose pose is nearest ``target`` (an
    ExpertTarget): the smallest |D - D_target| + ||P - P_target|| (px), ties going to the
    candidate that enters the target's daughter, then to the lower number."""

    def cost(c: Candidate) -> tuple[float, int, int]:
        gap = abs(c.d_px - target.d_target_px) + float(
            np.linalg.norm(c.tip_px - target.p_target_px)
        )
        return round(gap, 6), int(c.way != target.daughter), c.number

    return min(candidates, key=cost).number


class ScriptedInput:
    """Answers as a person would through :class:`TerminalInput`'s path, by picking the
    candidate nearest the scripted oracle's pose at the same junction (skipping where the
    oracle declines, e.g. while the junction is still far ahead).

    ``oracle``: an :class:`~cathlog.control.expert.OracleExpert` (default: one on the vision
    pipeline, created at the first prompt)."""

    who = WHO_SCRIPTED
    measures_time = False

    def __init__(self, oracle=None):
        self.oracle = oracle
        self._episode = -1
        self.asked = 0  # prompts seen
        self.answered = 0  # candidates picked

    def choose(self, prompt: Prompt) -> Choice:

        self.asked += 1
        if self.oracle is None:
            base = prompt.env.unwrapped
            self.oracle = OracleExpert(pose_source=make_pose_source("vision", base, track=False))
        if prompt.episode != self._episode:
            self._episode = prompt.episode
            self.oracle.reset(prompt.episode)
        target = self.oracle.target(prompt.env, prompt.junction)
        if target is None or not prompt.candidates:
            return Choice(skip=True, answer="s")
        k = nearest_candidate(prompt.candidates, target)
        self.answered += 1
        return Choice(
            candidate=k,
            answer=str(k),
            meta={"oracle_d_px": float(target.d_target_px), "oracle_daughter": target.daughter},
        )

    def ask_side(self, prompt: Prompt) -> int | None:
        return 0  # it never types a pose
