# Copyright 2026 dialoc_ros developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Checkpoints: read once, and the resume file in the same format as checkpoints."""

from dataclasses import replace

from dialoc_ros.model import checkpoint
from dialoc_ros.model.config import preset
from dialoc_ros.model.factory import build_model
import pytest
import torch


def test_load_reads_the_file_once(tiny_checkpoint, monkeypatch):
    """Check checkpoint.load opens the file one time, not once for weights and again for config."""
    calls = []
    real = torch.load

    def counting(*args, **kwargs):
        calls.append(args[0])
        return real(*args, **kwargs)

    monkeypatch.setattr(torch, 'load', counting)
    model, config, meta = checkpoint.load(tiny_checkpoint)
    assert len(calls) == 1
    assert meta['format'] == checkpoint.FORMAT and 'model' not in meta


def _run_state():
    from dialoc_ros.model.train import warmup_cosine

    torch.manual_seed(0)
    config = preset('test')
    model = build_model(config.model)
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-3)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, warmup_cosine(2, 10))
    loss = sum(p.float().pow(2).sum() for p in model.parameters() if p.requires_grad)
    loss.backward()
    optimizer.step()
    scheduler.step()
    return config, model, optimizer, scheduler


def test_resume_file_round_trip_and_format(tmp_path):
    """Check save_resume/load_resume restore the optimiser and scheduler, with the format tag."""
    config, model, optimizer, scheduler = _run_state()
    path = tmp_path / 'run' / 'last.pt'
    checkpoint.save_resume(path, model, config, optimizer, scheduler, epoch=3, best=12.5, step=7)
    state = checkpoint.load_resume(path, config.model)
    assert state['format'] == checkpoint.FORMAT and state['versions'] == checkpoint.versions()
    assert (state['epoch'], state['best'], state['step']) == (3, 12.5, 7)
    fresh_model = build_model(config.model)
    fresh_model.load_state_dict(state['model'])
    fresh_opt = torch.optim.AdamW(fresh_model.parameters(), lr=1e-3)
    fresh_opt.load_state_dict(state['optimizer'])
    fresh_sched = torch.optim.lr_scheduler.LambdaLR(fresh_opt, lambda s: 1.0)
    fresh_sched.load_state_dict(state['scheduler'])
    assert fresh_sched.last_epoch == scheduler.last_epoch == 1
    assert fresh_opt.state_dict()['state'].keys() == optimizer.state_dict()['state'].keys()
    loaded, saved_config, _ = checkpoint.load(path)          # also a model checkpoint
    assert saved_config == config


def test_resume_refuses_another_architecture_and_a_plain_checkpoint(tmp_path, tiny_checkpoint):
    """Check a resume file of another architecture, or a model checkpoint, is refused."""
    config, model, optimizer, scheduler = _run_state()
    path = tmp_path / 'last.pt'
    checkpoint.save_resume(path, model, config, optimizer, scheduler, epoch=0, best=0.0, step=1)
    other = replace(config.model, fusion_depth=2)
    with pytest.raises(checkpoint.CheckpointError, match='fusion_depth: 1 vs 2'):
        checkpoint.load_resume(path, other)
    with pytest.raises(checkpoint.CheckpointError, match='not a resume file'):
        checkpoint.load_resume(tiny_checkpoint, config.model)
    with pytest.raises(checkpoint.CheckpointError, match='file not found'):
        checkpoint.load_resume(tmp_path / 'none.pt', config.model)


def test_resume_reads_an_untagged_resume_file(tmp_path):
    """Check a last.pt written before the format tag (as train.py wrote it) still resumes."""
    config, model, optimizer, scheduler = _run_state()
    path = tmp_path / 'last.pt'
    torch.save({'config': config.to_dict(), 'model': model.state_dict(),
                'optimizer': optimizer.state_dict(), 'scheduler': scheduler.state_dict(),
                'epoch': 2, 'best': 1.0, 'step': 9}, path)
    assert checkpoint.load_resume(path, config.model)['step'] == 9
