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

"""Checkpoints: read once, the resume file in the same format, and weight averages."""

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


def _saved(path, config, seed):
    """Save a freshly initialised model of ``config`` (seed ``seed``) to ``path``."""
    torch.manual_seed(seed)
    model = build_model(config.model)
    checkpoint.save(path, model, config, epoch=seed)
    return model.state_dict()


def test_average_is_the_mean_of_the_weights(tmp_path):
    """Check `dialoc average` writes the elementwise mean as a checkpoint with its record."""
    from dialoc_ros.cli import main

    config = preset('test')
    a = _saved(tmp_path / 'a.pt', config, 1)
    b = _saved(tmp_path / 'b.pt', config, 2)
    assert main(['average', str(tmp_path / 'a.pt'), str(tmp_path / 'b.pt'),
                 '--out', str(tmp_path / 'avg.pt')]) == 0
    model, _, meta = checkpoint.load(tmp_path / 'avg.pt', expected=config.model)
    state = model.state_dict()
    floats = [k for k, v in a.items() if v.is_floating_point()]
    assert floats and any(not torch.equal(a[k], b[k]) for k in floats)
    for k in floats:
        torch.testing.assert_close(state[k], (a[k] + b[k]) / 2)
    assert [r['epoch'] for r in meta['averaged_from']] == [1, 2]
    # --out is not overwritten without --force
    assert main(['average', str(tmp_path / 'a.pt'), str(tmp_path / 'b.pt'),
                 '--out', str(tmp_path / 'avg.pt')]) == 2


def test_average_refuses_what_cannot_be_averaged(tmp_path, capsys):
    """Check one checkpoint, or two architectures, is refused in one line naming the file."""
    from dialoc_ros.cli import main

    config = preset('test')
    _saved(tmp_path / 'a.pt', config, 1)
    other = replace(config, model=replace(config.model, head_channels=config.model.head_channels
                                          * 2))
    _saved(tmp_path / 'wide.pt', other, 2)
    assert main(['average', str(tmp_path / 'a.pt'), '--out', str(tmp_path / 'x.pt')]) == 2
    assert 'at least two' in capsys.readouterr().err
    assert main(['average', str(tmp_path / 'a.pt'), str(tmp_path / 'wide.pt'),
                 '--out', str(tmp_path / 'x.pt')]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'wide.pt' in err and 'head_channels' in err
    assert not (tmp_path / 'x.pt').exists()
