"""A person as the expert: designate the target pose at a terminal, then watch the correction.

At each junction :class:`HumanExpert` writes the current camera frame and a few candidate poses
(the catheter just before the branch point with the bend turned to evenly spaced angles: the
paper's "predefined library" of postures) as PNG files, lists them with their D, tip pixel and
the way each would take, and reads one line:

* ``N``: take candidate N;
* ``D COL ROW [PUSH_MM]``: target bend offset D (px) and tip pixel (col, row), optionally the
  push past the pose (mm; default ``push_mm``);
* ``D``: target bend offset only, the tip where it is now;
* ``s`` (or an empty input stream): no correction here, the policy acts.

One view cannot tell a bend leaning towards the camera from its mirror leaning away. Where that
matters (the mirror pose would take another way, by the simulator's rule), a candidate carries
its own side (the list says "leans towards/away from the camera"), and after a typed pose the
person is asked on which side of the image plane the branch lies (``t`` towards the camera,
``a`` away, ``e`` either); the answer is the target's ``side``.

While the loop runs, each iteration's errors and commands are written out; at the end, the
outcome and the final frame's PNG. Streams are injectable, so a script (``io.StringIO``) can
play the person in tests. :func:`run_human_episode` runs a whole episode with a person at the
junctions and the push-forward demonstrator in between.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, TextIO

import cv2
import numpy as np

from cathlog.control.demonstrator import make_demonstrator
from cathlog.control.expert import (
    Expert,
    ExpertTarget,
    Junction,
    OracleConfig,
    bend_side,
    render_pose,
)
from cathlog.control.expert_input import Candidate, ExpertInput, Prompt, TerminalInput
from cathlog.control.expert_screen import junction_view, write_view
from cathlog.control.pose_source import PoseSource, make_pose_source
from cathlog.control.rollout import EpisodeResult, run_episode


def predicted_way(env, arc_mm: float, theta_rad: float) -> str:
    """The vessel the tip would take at branch ``arc_mm`` of its vessel with bend θ, by the
    simulator's rule without its noise (for labelling candidates)."""
    sim = env.unwrapped.sim
    margins = sim.way_margins(arc_mm, theta_rad)
    best = max(margins, key=margins.__getitem__)
    return sim.tip_vessel if best is None else best


class HumanExpert(Expert):
    """Asks a person for the target pose (see the module docstring).

    Args:
        input: where answers are read from (default ``sys.stdin``), when ``chooser`` is None.
        output: where prompts and progress go (default ``sys.stdout``).
        image_dir: folder for the PNG files (created).
        candidates: number of candidate poses offered (bend angles 360 / n apart).
        clearance_mm: candidates put the tip this far before the branch point, mm.
        push_mm: default push past the designated pose, mm (crosses the junction).
        pose_source: extracts D and the tip from candidate images; default vision.
        max_tries: unreadable answers before the junction is skipped.
        chooser: the :class:`~cathlog.control.expert_input.ExpertInput` that answers
            (default a :class:`~cathlog.control.expert_input.TerminalInput` on ``input``);
            a :class:`~cathlog.control.expert_input.ScriptedInput` answers through the same
            path.
        view: write the annotated junction view (``..._view.png``) the prompt points to.
        max_ahead_mm: do not ask while the branch point is farther ahead than this (the
            oracle's rule: a detection can fire early), mm.
        write_images: also write the bare current and candidate frames as PNG files.
    """

    name = "human"

    def __init__(
        self,
        *,
        input: TextIO | None = None,
        output: TextIO | None = None,
        image_dir: str | Path = "recordings/human",
        candidates: int = 6,
        clearance_mm: float = 2.0,
        push_mm: float = 4.0,
        pose_source: PoseSource | None = None,
        max_tries: int = 3,
        chooser: ExpertInput | None = None,
        view: bool = True,
        max_ahead_mm: float = OracleConfig().max_ahead_mm,
        write_images: bool = True,
    ):
        self.output = output if output is not None else sys.stdout
        self.chooser = chooser or TerminalInput(input, self.output, max_tries=max_tries)
        self.image_dir = Path(image_dir)
        self.n_candidates = candidates
        self.clearance_mm = clearance_mm
        self.push_mm = push_mm
        self.pose_source = pose_source
        self.view = view
        self.max_ahead_mm = max_ahead_mm
        self.write_images = write_images
        self.episode = 0
        self._env = None
        self._rng: np.random.Generator | None = None
        self._declined: set[str] = set()
        self.asked = 0  # junctions the person was asked about
        self.decision_wall_s: list[float] = []  # each answered decision's wall time, s

    def reset(self, episode: int) -> None:
        self.episode = episode
        self._rng = None  # spawned from the episode's seed at its first junction
        self._declined: set[str] = set()  # junctions skipped: the policy's for this episode

    def _say(self, text: str) -> None:
        self.output.write(text + "\n")
        self.output.flush()

    def _write_png(self, name: str, image: np.ndarray) -> Path | None:
        if not self.write_images:
            return None
        self.image_dir.mkdir(parents=True, exist_ok=True)
        path = self.image_dir / name
        cv2.imwrite(str(path), image)
        return path

    def _candidates(self, env, junction: Junction, stem: str) -> list[Candidate]:
        base = env.unwrapped
        sim = base.sim
        depth = sim.state.depth + (junction.arc_mm - self.clearance_mm - sim.tip_arc)
        out = []
        for k in range(self.n_candidates):
            theta = 2 * math.pi * k / self.n_candidates
            frame = render_pose(base, depth, theta, self._rng)
            reading = self.pose_source(frame)
            d = reading.bend_offset_px if reading.ok else float(frame.bend_offset_px)
            tip = reading.tip_px if reading.ok else np.asarray(frame.tip_px, float)
            way = predicted_way(base, junction.arc_mm, theta)
            mirrored = predicted_way(base, junction.arc_mm, -theta) != way
            self._write_png(f"{stem}_candidate{k + 1}.png", frame.image)
            out.append(
                Candidate(
                    number=k + 1,
                    d_px=float(d),
                    tip_px=np.asarray(tip, float),
                    theta_deg=math.degrees(theta),
                    way=way,
                    side=bend_side(theta) if mirrored else 0,
                    image=frame.image,
                    catheter_px=np.asarray(frame.catheter_px, float),
                    tip_direction=np.asarray(frame.tip_direction, float),
                )
            )
        return out

    def _side_matters(self, env, junction: Junction, d_px: float) -> bool:
        """Whether the bend that shows ``d_px`` takes another way leaning the other side."""
        if not math.isfinite(junction.arc_mm):
            return True  # nothing known of the junction: ask
        base = env.unwrapped
        d_max = base.config.catheter.max_offset_mm / base.camera.spec.mm_per_px
        theta = math.acos(max(-1.0, min(1.0, d_px / d_max)))
        ways = {predicted_way(base, junction.arc_mm, t) for t in (theta, -theta)}
        return len(ways) > 1

    def target(self, env, junction: Junction) -> ExpertTarget | None:
        base = env.unwrapped
        self._env = base
        if junction.key in self._declined:
            return None  # skipped once: not asked again at every step of this episode
        if (
            math.isfinite(junction.arc_mm)
            and junction.arc_mm - base.sim.tip_arc > self.max_ahead_mm
        ):
            return None  # not yet: the pose is set up at the junction
        if self.pose_source is None:
            self.pose_source = make_pose_source("vision", base, track=False)
        if self._rng is None:  # spawned, not drawn: the physics stream stays the env's alone
            self._rng = base.spawn_rng()
        stem = f"ep{self.episode:03d}_{junction.key.replace('@', '_')}"
        frame = base.frame()
        now = self.pose_source(frame)
        current = self._write_png(f"{stem}_current.png", frame.image)
        offered = self._candidates(env, junction, stem) if math.isfinite(junction.arc_mm) else []
        tip_now = now.tip_px if now.ok else np.asarray(frame.tip_px, float)
        d_now = now.bend_offset_px if now.ok else float(frame.bend_offset_px)
        prompt = Prompt(
            episode=self.episode,
            junction=junction,
            target_vessel=base.phantom.target.vessel,
            tip_px=np.asarray(tip_now, float),
            d_px=float(d_now),
            candidates=tuple(offered),
            env=env,
        )
        if self.view and offered:
            path = write_view(
                self.image_dir / f"{stem}_view.png", junction_view(base, prompt, frame.image)
            )
            prompt = replace(prompt, view=path)
        self.asked += 1
        self._say(
            f"\nBifurcation {junction.key} ahead. Tip at ({tip_now[0]:.0f}, {tip_now[1]:.0f}) px, "
            f"D = {d_now:+.1f} px."
            + (f" Current frame: {current}" if current else "")
            + (f"\nAnnotated view: {prompt.view}" if prompt.view else "")
        )
        leans = {1: ", leans towards the camera", -1: ", leans away from the camera", 0: ""}
        for c in offered:
            shown = (
                f"   {self.image_dir / f'{stem}_candidate{c.number}.png'}"
                if self.write_images
                else ""
            )
            self._say(
                f"  {c.number}: D = {c.d_px:+6.1f} px, tip ({c.tip_px[0]:.0f}, "
                f"{c.tip_px[1]:.0f}) px, enters {c.way}{leans[c.side]}{shown}"
            )
        started = time.monotonic()
        choice = self.chooser.choose(prompt)
        if choice.skip:
            self._declined.add(junction.key)
            return None
        if choice.candidate:
            c = offered[choice.candidate - 1]
            d, tip, push, way, image, side = (
                c.d_px,
                c.tip_px.copy(),
                self.push_mm,
                c.way,
                c.image,
                c.side,
            )
        else:
            values = choice.typed
            d = values[0]
            tip = np.array(values[1:3]) if len(values) >= 3 else np.asarray(tip_now, float).copy()
            push = values[3] if len(values) == 4 else self.push_mm
            way, image = "", None
            side = self.chooser.ask_side(prompt) if self._side_matters(env, junction, d) else 0
            if side is None:
                self._say("no answer: skipping this junction")
                return None
        wall_s = time.monotonic() - started if self.chooser.measures_time else 0.0
        self.decision_wall_s.append(wall_s)
        self._say(f"target: D = {d:+.1f} px, tip ({tip[0]:.0f}, {tip[1]:.0f}) px")
        return ExpertTarget(
            side=side,
            junction=junction.key,
            d_target_px=float(d),
            p_target_px=np.asarray(tip, float),
            daughter=way,
            push_mm=float(push),
            source=self.name,
            image=image if image is not None else frame.image,
            meta={
                "answer": choice.answer,
                "designated_by": self.chooser.who,
                "designation": "candidate" if choice.candidate else "typed",
                "candidate": int(choice.candidate),
                "candidates": [c.to_dict() for c in offered],
                "decision_wall_s": float(wall_s),
                "view": str(prompt.view or ""),
                **choice.meta,
            },
        )

    def watch(self, step) -> None:
        self._say(
            f"  iteration {step.iteration + 1}: e_trans {step.e_trans_cm:+.2f} cm, "
            f"e_rot {step.e_rot_deg:+.1f} deg -> push {step.translation_mm:+.2f} mm, "
            f"rotate {step.rotation_deg:+.1f} deg"
        )

    def finish(self, record: dict[str, Any]) -> None:
        s = record["summary"]
        outcome = "converged" if s["success"] else f"stopped ({s['reason']})"
        where = record["entered"] or "no crossing"
        line = (
            f"correction {outcome} after {s['iterations']} iterations: e_trans "
            f"{s['e_trans_cm']:+.2f} cm, e_rot {s['e_rot_deg']:+.1f} deg; at the junction: {where}"
        )
        if self._env is not None and self.write_images:
            stem = f"ep{self.episode:03d}_{record['junction']['key'].replace('@', '_')}"
            line += (
                f". Final frame: {self._write_png(f'{stem}_final.png', self._env.frame().image)}"
            )
        self._say(line)


def run_human_episode(
    env,
    *,
    seed: int = 0,
    input: TextIO | None = None,
    output: TextIO | None = None,
    image_dir: str | Path = "recordings/human",
    pose_source: str = "vision",
    episode: int = 0,
) -> EpisodeResult:
    """One episode of ``env`` (a BifurcationNavEnv) with a person as the expert at every
    junction and the push-forward demonstrator between them; returns the episode's result."""
    expert = HumanExpert(input=input, output=output, image_dir=image_dir)
    wrapped, policy = make_demonstrator(env, expert=expert, pose_source=pose_source)
    result = run_episode(wrapped, policy, episode, seed)
    expert._say(
        f"episode {'reached the target' if result.success else 'failed: ' + result.failure} "
        f"in {result.steps} steps, {result.sim_time_s:.1f} s"
    )
    return result
