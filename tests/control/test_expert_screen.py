"""The human expert's input seam and screen: one keystroke on a terminal, the scripted
stand-in through the same path, and the annotated view read back as an image."""

from __future__ import annotations

import io
import os

import cv2
import numpy as np

from cathlog.control import ground_truth_pose
from cathlog.control.eil import zone_junction
from cathlog.control.expert import OracleExpert
from cathlog.control.expert_input import ScriptedInput, TerminalInput, nearest_candidate
from cathlog.control.expert_screen import PALETTE, ZOOM_W
from cathlog.control.human import HumanExpert
from tests.control.worlds import drive_to_zone


def _expert(tmp_path, chooser):
    expert = HumanExpert(
        output=io.StringIO(), image_dir=tmp_path, pose_source=ground_truth_pose, chooser=chooser
    )
    expert.reset(0)
    return expert


class KeysOnPrompt(io.StringIO):
    """A person at a pty: types the next key when the prompt asks for one (keys typed before
    the terminal is in cbreak mode wait for Enter, as on any terminal)."""

    def __init__(self, master: int, keys: bytes):
        super().__init__()
        self.master, self.keys = master, list(keys)

    def write(self, text: str) -> int:
        if text.startswith("Press 1-") and self.keys:
            os.write(self.master, bytes([self.keys.pop(0)]))
        return super().write(text)


def test_one_keystroke_on_a_terminal_picks_a_candidate(tiny_env, tmp_path):
    drive_to_zone(tiny_env, 0)
    master, slave = os.openpty()
    with os.fdopen(slave, "r", buffering=1) as tty_in:
        shown = KeysOnPrompt(master, b"x3")  # a wrong key first, then 3 (no Enter)
        chooser = TerminalInput(tty_in, shown)
        assert chooser.keystrokes  # a tty: no Enter needed
        target = _expert(tmp_path, chooser).target(tiny_env, zone_junction(tiny_env, {}))
    os.close(master)
    assert "key 'x': press 1-6, t or s" in shown.getvalue()
    assert target.meta["candidate"] == 3 and target.meta["designated_by"] == "person"
    assert target.meta["decision_wall_s"] > 0.0  # a person's decision time is measured
    assert target.d_target_px == target.meta["candidates"][2]["d_px"]


def test_the_scripted_input_picks_the_candidate_nearest_the_oracles_pose(tiny_env, tmp_path):
    drive_to_zone(tiny_env, 0)
    junction = zone_junction(tiny_env, {})
    target = _expert(tmp_path, ScriptedInput()).target(tiny_env, junction)
    oracle = OracleExpert()
    oracle.reset(0)
    planned = oracle.target(tiny_env, junction)
    gaps = [
        abs(c["d_px"] - planned.d_target_px)
        + np.hypot(*(np.array(c["tip_px"]) - planned.p_target_px))
        for c in target.meta["candidates"]
    ]
    assert target.meta["candidate"] == int(np.argmin(gaps)) + 1
    assert target.meta["designated_by"] == "scripted:nearest-oracle"
    assert target.meta["decision_wall_s"] == 0.0
    assert target.daughter == planned.daughter  # here the nearest one enters its daughter


def test_the_view_draws_every_candidate_in_its_colour_beside_the_roadmap(tiny_env, tmp_path):
    drive_to_zone(tiny_env, 0)
    expert = _expert(tmp_path, ScriptedInput())
    target = expert.target(tiny_env, zone_junction(tiny_env, {}))
    view = cv2.imread(target.meta["view"])
    assert view is not None and view.shape[1] > ZOOM_W  # the zoom and the roadmap column
    zoom = view[:, :ZOOM_W]
    for colour in PALETTE[:6]:  # every candidate is drawn on the frame in its colour
        assert (np.abs(zoom.astype(int) - colour).sum(axis=2) < 30).sum() > 50, colour
    assert "Annotated view:" in expert.output.getvalue()


def test_nearest_candidate_breaks_ties_towards_the_daughter():
    from types import SimpleNamespace

    from cathlog.control.expert_input import Candidate

    def cand(n, way):
        z = np.zeros(2)
        return Candidate(n, 10.0, z, 0.0, way, 0, np.zeros((1, 1), np.uint8), z[None], z)

    target = SimpleNamespace(d_target_px=10.0, p_target_px=np.zeros(2), daughter="b")
    assert nearest_candidate((cand(1, "a"), cand(2, "b")), target) == 2


class BrowserOnPrompt(io.StringIO):
    """A person at a browser: when the address is printed, loads the page and its image and
    clicks candidate 2 (a POST, as the page's button does)."""

    def __init__(self):
        super().__init__()
        self.page = self.image = b""
        self.thread = None

    def write(self, text: str) -> int:
        if text.startswith("Open http://127.0.0.1:"):
            import threading
            import urllib.request

            url = text.split()[1]

            def person():
                self.page = urllib.request.urlopen(url, timeout=30).read()
                self.image = urllib.request.urlopen(url + "view.png", timeout=30).read()
                bad = urllib.request.Request(url + "choose", data=b"k=9", method="POST")
                try:
                    urllib.request.urlopen(bad, timeout=30)
                except urllib.error.HTTPError as err:
                    assert err.code == 400  # no candidate 9: refused, still waiting
                ok = urllib.request.Request(url + "choose", data=b"k=2", method="POST")
                urllib.request.urlopen(ok, timeout=30).read()

            self.thread = threading.Thread(target=person)
            self.thread.start()
        return super().write(text)


def test_the_web_page_shows_the_view_and_a_click_chooses(tiny_env, tmp_path):
    from cathlog.control.expert_web import WebInput

    drive_to_zone(tiny_env, 0)
    browser = BrowserOnPrompt()
    expert = _expert(tmp_path, WebInput(browser, timeout_s=120))
    target = expert.target(tiny_env, zone_junction(tiny_env, {}))
    browser.thread.join(30)
    assert target.meta["candidate"] == 2 and target.meta["designated_by"] == "person"
    assert b"2: " in browser.page and b"view.png" in browser.page
    assert browser.image.startswith(b"\x89PNG")
