"""last.pt's replay buffer: a buffer not yet full keeps its rows and not its capacity, and comes back the same."""

import io

import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, ReplayBuffer

from trl_torchrl.learn.checkpointer import load_state, state


def buffer(capacity, rows):
    rb = ReplayBuffer(storage=LazyTensorStorage(capacity), batch_size=4)
    if rows:
        rb.extend(TensorDict({"observation": torch.arange(rows * 30.0).reshape(rows, 15, 2)}, [rows]))
    return rb


def saved_bytes(obj):
    out = io.BytesIO()
    torch.save(obj, out)
    return len(out.getvalue())


def test_a_partly_filled_buffer_saves_its_rows_and_restores_them_in_place():
    rb = buffer(100_000, 10)
    assert saved_bytes(state(rb)) < 20_000 < saved_bytes(rb.state_dict())  # TorchRL's: the whole capacity
    restored = buffer(100_000, 0)
    load_state(restored, state(rb))
    assert len(restored) == 10 and torch.equal(restored.storage[:10]["observation"], rb.storage[:10]["observation"])
    for b in (rb, restored):  # the next write lands after the restored rows, as it would have
        b.extend(TensorDict({"observation": torch.full((3, 15, 2), -1.0)}, [3]))
    assert torch.equal(restored.storage[:13]["observation"], rb.storage[:13]["observation"])


def test_an_empty_and_a_full_buffer_round_trip():
    empty = buffer(50, 0)
    load_state(empty, state(buffer(50, 0)))
    assert len(empty) == 0
    full, restored = buffer(5, 7), buffer(5, 1)  # wrapped: TorchRL's own state, cursor included
    load_state(restored, state(full))
    assert torch.equal(restored.storage[:5]["observation"], full.storage[:5]["observation"])
    assert restored._writer._cursor == full._writer._cursor == 2
