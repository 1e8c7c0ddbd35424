"""Crafted checkpoints: a plain ``env`` entry never makes SB3 import a module, keys outside the
allowlist are refused before SB3 sees the file, and the phantom a checkpoint names is its
attachment (checked by SHA-256) or refused, never a path opened from the file."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import zipfile

import pytest

from cathlog.errors import CheckpointError, PhantomError
from cathlog.train import EvalConfig, evaluate, train
from cathlog.train.checkpoint import (
    META_MEMBER,
    PHANTOM_MEMBER,
    checkpoint_phantom,
    load_checkpoint,
    read_checkpoint_info,
)
from tests.train.conftest import TINY_ENV, tiny_config
from tests.untrusted.craft import text, y_phantom


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A two-episode SAC run trained on a phantom *file* (so its checkpoint carries it)."""
    tmp = tmp_path_factory.mktemp("trust")
    phantom = tmp / "y.json"
    phantom.write_text(text(y_phantom()))
    env = dataclasses.replace(TINY_ENV, phantom=str(phantom))
    config = tiny_config(tmp, "sac", episodes=2, env=env, checkpoint_every=0)
    result = train(config)
    return result.out / "checkpoints" / "final.zip", phantom


def _rewrite(src, dst, data=None, meta=None, drop=()):
    """Copy a checkpoint, passing ``data`` / the cathlog metadata through the given edits."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if item.filename in drop:
                continue
            blob = zin.read(item.filename)
            edit = {"data": data, META_MEMBER: meta}.get(item.filename)
            if edit is not None:
                doc = json.loads(blob)
                edit(doc)
                blob = json.dumps(doc).encode()
            zout.writestr(item, blob)
    return dst


_PROBE = """
import sys
from stable_baselines3 import SAC
from cathlog.train.checkpoint import load_checkpoint
path, how = sys.argv[1], sys.argv[2]
try:
    load_checkpoint(path) if how == "cathlog" else SAC.load(path, device="cpu")
    outcome = "loaded"
except Exception as err:
    outcome = type(err).__name__
print("RESULT", outcome, "this" in sys.modules)
"""


def _probe(path, how):
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, str(path), how], capture_output=True, text=True, timeout=120
    ).stdout
    return out, out.strip().splitlines()[-1].split()[1:]


def test_a_plain_env_entry_never_imports_the_module_it_names(run, tmp_path):
    ckpt, _ = run
    attack = _rewrite(
        ckpt, tmp_path / "attack.zip", data=lambda d: d.update(env="this:CartPole-v1")
    )
    # the attack is real: stable-baselines3's own load imports `this` (the Zen of Python)
    out, (_, imported) = _probe(attack, "sb3")
    assert imported == "True" and "Beautiful is better than ugly" in out
    # cathlog's load replaces env with None: the model loads and nothing was imported
    out, (outcome, imported) = _probe(attack, "cathlog")
    assert (outcome, imported) == ("loaded", "False") and "Beautiful" not in out


def test_cathlog_sim_with_the_attack_checkpoint_never_prints_the_zen_of_python(run, tmp_path):
    """The issue's reproduction: ``cathlog sim --policy FILE.zip`` imported ``this``."""
    ckpt, phantom = run
    attack = _rewrite(
        ckpt, tmp_path / "attack.zip", data=lambda d: d.update(env="this:CartPole-v1")
    )
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "cathlog.cli",
            "sim",
            "--policy",
            str(attack),
            "--episodes",
            "1",
            "--phantom",
            str(phantom),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert "Beautiful is better than ugly" not in done.stdout + done.stderr
    assert done.returncode == 0, done.stderr[-2000:]
    first = done.stdout.strip().splitlines()[0]  # one JSON line per episode, then a summary
    assert json.loads(first)["episode"] == 0 and "crafted-y" in done.stdout


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            lambda d: d.update(device="cuda:7"),
            r"keys a SAC or TD3 checkpoint does not have \('device'\)",
        ),
        (lambda d: d.update(evil_env="this:CartPole-v1"), r"'evil_env'"),
        (lambda d: d.update(gamma={"a": 1}), r"'gamma' is a dict"),
        (lambda d: d["policy_kwargs"].update(optimizer_class="x"), r"optimizer_class"),
    ],
)
def test_keys_and_values_outside_the_allowlist_are_refused(run, tmp_path, edit, message):
    ckpt, _ = run
    bad = _rewrite(ckpt, tmp_path / "bad.zip", data=edit)
    with pytest.raises(CheckpointError, match=message):
        load_checkpoint(bad)
    with pytest.raises(CheckpointError, match=message):
        read_checkpoint_info(bad)


def test_a_deep_or_oversized_member_is_a_clear_error(run, tmp_path):
    ckpt, _ = run
    deep = _rewrite(ckpt, tmp_path / "deep.zip", meta=lambda m: m.update(x=[[[[[[[[[[1]]]]]]]]]]))
    from cathlog import untrusted

    with untrusted.using(untrusted.Limits(json_depth=8)):
        with pytest.raises(CheckpointError, match="JSON nesting: depth 11 exceeds the limit"):
            read_checkpoint_info(deep)
        with pytest.raises(CheckpointError, match="checkpoint_bytes"):
            with untrusted.using(untrusted.Limits(checkpoint_bytes=1000)):
                read_checkpoint_info(ckpt)
    with untrusted.using(untrusted.Limits(checkpoint_unpacked_bytes=1000)):
        with pytest.raises(CheckpointError, match=r"members: \d+ bytes unpacked exceeds"):
            load_checkpoint(ckpt)
    wrong = _rewrite(ckpt, tmp_path / "wrong.zip", meta=lambda m: m.update(episode="many"))
    with pytest.raises(CheckpointError, match="field 'episode' is str, expected int"):
        read_checkpoint_info(wrong)


def test_the_checkpoint_carries_its_phantom_checked_by_sha256(run, tmp_path):
    ckpt, phantom = run
    info = read_checkpoint_info(ckpt)
    assert info.phantom == str(phantom) and info.phantom_text == phantom.read_text()
    assert checkpoint_phantom(info) == (str(phantom), phantom.read_text())
    with zipfile.ZipFile(ckpt) as z, zipfile.ZipFile(tmp_path / "swap.zip", "w") as out:
        for item in z.infolist():
            blob = z.read(item.filename)
            out.writestr(item, blob.replace(b"crafted-y", b"crafted-z"))
    with pytest.raises(CheckpointError, match="SHA-256 differs"):
        read_checkpoint_info(tmp_path / "swap.zip")


def test_eval_runs_on_the_attached_phantom_not_on_the_path_the_file_names(run, tmp_path):
    ckpt, phantom = run
    moved = _rewrite(
        ckpt,
        tmp_path / "moved.zip",
        meta=lambda m: m["config"]["env"].update(phantom=str(tmp_path / "gone.json")),
    )
    out = tmp_path / "ev"
    result = evaluate(EvalConfig(checkpoint=str(moved), episodes=1, out=str(out), progress=False))
    assert result.episodes == 1
    assert (out / "phantom.json").read_text() == phantom.read_text()  # the attachment, verbatim
    config = json.loads((out / "eval-config.json").read_text())
    assert config["env"]["phantom"] == str(out / "phantom.json")


def test_dev_zero_named_by_a_checkpoint_is_refused_and_nothing_is_written(run, tmp_path):
    ckpt, _ = run
    zero = _rewrite(
        ckpt,
        tmp_path / "zero.zip",
        meta=lambda m: m["config"]["env"].update(phantom="/dev/zero"),
        drop=(PHANTOM_MEMBER,),
    )
    out = tmp_path / "ev"
    with pytest.raises(CheckpointError, match=r"'/dev/zero', which it does not carry"):
        evaluate(EvalConfig(checkpoint=str(zero), episodes=1, out=str(out), progress=False))
    assert not out.exists()
    # named by the user on purpose, /dev/zero is refused before anything is written too
    with pytest.raises(PhantomError, match="not a regular file"):
        evaluate(
            EvalConfig(
                checkpoint=str(ckpt), phantom="/dev/zero", episodes=1, out=str(out), progress=False
            )
        )
    assert not out.exists()


def test_the_cli_refuses_dev_zero_with_exit_2(run, tmp_path, capsys):
    from cathlog.cli import main

    ckpt, _ = run
    out = tmp_path / "ev"
    code = main(["eval", "--checkpoint", str(ckpt), "--phantom", "/dev/zero", "--out", str(out)])
    assert code == 2 and "not a regular file" in capsys.readouterr().err
    assert not out.exists()
