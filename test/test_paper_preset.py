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

"""The paper preset end to end on a tiny limit, with MiniLM in place of BERT-base."""

import json
from pathlib import Path

from dialoc_ros.cli import main
import pytest


def _paper(data: Path, out: Path, *sets: str) -> int:
    args = ['train', '--preset', 'paper', '--data', str(data), '--out', str(out),
            '--cache', str(out.parent / 'cache'), '--quiet', '--device', 'cpu',
            '--set', 'model.text_encoder=']
    for s in sets:
        args += ['--set', s]
    return main(args)


def test_paper_preset_follows_the_text_encoder(tiny_synth, tmp_path):
    """
    Check the paper preset trains with MiniLM: text_dim follows the encoder (384, not 768).

    Two of ViT-B's twelve blocks and one fusion block of three keep its checkpoints (and the
    run's disk) small; the widths and the rest of the preset are the paper's.
    """
    out = tmp_path / 'paper'
    assert _paper(tiny_synth, out, 'train.epochs=1', 'train.train_limit=2',
                  'train.batch_size=2', 'train.val_limit=2', 'train.max_turns=2',
                  'train.augment=false', 'model.vit_depth=2',
                  'model.fusion_depth=1') == 0
    from dialoc_ros.model import checkpoint

    _, saved, _ = checkpoint.load(out / 'best.pt')
    assert saved.model.text_dim == 384 and saved.model.vit == 'vit_base_patch16_224'
    assert json.loads((out / 'config.json').read_text())['model']['text_dim'] == 384


def test_paper_preset_refuses_a_text_dim_that_does_not_fit(tiny_synth, tmp_path, capsys):
    """Check an explicit model.text_dim that disagrees with the encoder fails before training."""
    out = tmp_path / 'refused'
    assert _paper(tiny_synth, out, 'model.text_dim=768') == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert 'model.text_dim=768' in err and 'set model.text_dim=384' in err
    assert not (out / 'best.pt').exists()


def test_paper_preset_names_a_missing_text_encoder(tiny_synth, tmp_path, capsys):
    """Check the paper preset's BERT-base, absent here, is refused in one line."""
    assert main(['train', '--preset', 'paper', '--data', str(tiny_synth), '--out',
                 str(tmp_path / 'x'), '--quiet']) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'bert-base-uncased' in err


@pytest.fixture(autouse=True)
def _no_home_cache(monkeypatch, tmp_path):
    """Keep the text cache of these runs out of the user's home."""
    monkeypatch.setenv('DIALOC_CACHE_DIR', str(tmp_path / 'cache'))
