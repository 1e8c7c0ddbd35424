"""The speed work changes no bit of what is learned or recorded (issue 21).

One tiny ``sac-eil-gail`` run in image mode (the default 960x720 camera and perception, the
expert's corrections from episode 2, the discriminator, JPEG frames) is reduced to digests:
every ``train.mcap`` message decoded, in log-time order, per topic, and the attachments; and
the final checkpoint's policy and discriminator tensors. The expected digests were computed
on main at 9ce9983, before any speed change, with::

    PYTHONPATH=/tmp/speed-ref HF_HUB_OFFLINE=1 .venv/bin/python tests/train/test_same_learning.py

(``/tmp/speed-ref`` a clone of main). A change that means to alter learning or the recording
(new defaults, new observation fields, a new message field) changes them too: re-pin them with
that command on the new main, and say so in the commit. Metadata (versions, git commit, the
config, which may gain fields) is not digested.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import sys
import zipfile
from pathlib import Path

# Pinned on main 9ce9983; the messages re-pinned once since, for one explained change: the
# expert correction record gained who designated the pose (designated_by = "oracle" here, the
# human expert's fields appended as new optional protobuf fields). Every other topic, the
# policy and the discriminator are 9ce9983's to the bit.
EXPECTED = {
    "messages": "191f8bb515429d848bc9e91b42ce2f5291e38eecab3ac823959c36678e47ee94",
    "policy": "3036e773da6d72a2acc57dc5d00119f225bb3df965cc8d74f7bd8a21c4b191cf",
    "discriminator": "9a6b2d9d4ebaece3fb7759980c09ee70550959c9e055b71acdb2ca06da10a643",
}


def tiny_image_config(out: Path):
    from cathlog.sim.env import EnvConfig
    from cathlog.train.config import TrainConfig

    return TrainConfig(
        algo="sac-eil-gail",
        episodes=4,
        seed=1003,
        env=dataclasses.replace(EnvConfig(), max_steps=12),
        expert_data="in-memory",
        out=str(out),
        net_arch=(8,),
        disc_net_arch=(8,),
        batch_size=16,
        disc_batch_size=16,
        buffer_size=2_000,
        learning_starts=16,
        warmup_episodes=1,
        schedule_episodes=4,
        correction_start=1,
        checkpoint_every=0,
        progress=False,
        # the learner the digests were pinned with (SB3's: one gradient step, plain critics,
        # the time limit bootstrapped); the defaults since (4, layer-normed, the limit a
        # termination) change learning by design, not the speed work
        gradient_steps=1,
        critic_layer_norm=False,
        time_limit_bootstrap=True,
    )


def recording_digests(path: Path) -> dict[str, str]:
    """sha256 per topic of (log time, decoded message) in log-time order, and of all."""
    from cathlog.record.reader import open_recording

    per_topic: dict[str, hashlib._Hash] = {}
    whole = hashlib.sha256()
    counts: dict[str, int] = {}
    with open_recording(path) as reader:
        for _schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            body = decoded.SerializeToString(deterministic=True)
            item = channel.topic.encode() + message.log_time.to_bytes(8, "little") + body
            whole.update(item)
            per_topic.setdefault(channel.topic, hashlib.sha256()).update(item)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        for attachment in reader.iter_attachments():
            whole.update(attachment.name.encode() + hashlib.sha256(attachment.data).digest())
    out = {t: f"{h.hexdigest()[:16]} ({counts[t]})" for t, h in sorted(per_topic.items())}
    out["messages"] = whole.hexdigest()
    return out


def tensors_digest(state: dict) -> str:
    h = hashlib.sha256()
    for key in sorted(state):
        value = state[key]
        h.update(key.encode())
        if hasattr(value, "numpy"):
            h.update(value.detach().cpu().numpy().tobytes())
        else:  # an optimizer's nested state: its repr is exact for ints and floats
            h.update(repr(value).encode())
    return h.hexdigest()


def checkpoint_digests(path: Path) -> dict[str, str]:
    import torch

    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
        policy = torch.load(io.BytesIO(archive.read("policy.pth")), weights_only=True)
        disc_name = next(n for n in names if n.endswith("discriminator.pt"))
        disc = torch.load(io.BytesIO(archive.read(disc_name)), weights_only=True)
    return {"policy": tensors_digest(policy), "discriminator": tensors_digest(disc)}


def run_digests(out: Path) -> dict[str, str]:
    from cathlog.train.run import train
    from tests.train.conftest import TINY_ENV
    from tests.train.demos import demonstrations

    result = train(tiny_image_config(out), expert=demonstrations(TINY_ENV, episodes=2, seed=900))
    return {
        **recording_digests(result.recording),
        **checkpoint_digests(result.checkpoint),
        "timesteps": str(result.timesteps),
    }


def test_same_recording_and_parameters_as_main(tmp_path):
    got = run_digests(tmp_path / "run")
    assert {k: got[k] for k in EXPECTED} == EXPECTED, json.dumps(got, indent=1)


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        print(json.dumps(run_digests(Path(tmp) / "run"), indent=1))
    sys.exit(0)
