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

"""DiaLoc and LingUNet: shapes, the state updates, checkpoints, weights files, text encoder."""

from dataclasses import replace

from dialoc_ros.model import checkpoint
from dialoc_ros.model.config import Config, override, preset
from dialoc_ros.model.factory import build_model
from dialoc_ros.model.text import pad_features, TextCache
import pytest
import torch

TEST = preset('test')


def _inputs(model, batch=2, turns=3, tokens=5, dim=384):
    torch.manual_seed(0)
    h, w = model.input_hw
    masks = torch.ones(batch, turns, tokens, dtype=torch.bool)
    masks[0, :, 3:] = False
    return torch.randn(batch, 3, h, w), torch.randn(batch, turns, tokens, dim), masks


@pytest.mark.parametrize('arch,mode,accumulate', [
    (a, m, 'state') for a in ('dialoc', 'lingunet') for m in ('e', 'i', 'single')] + [
    ('dialoc', 'e', 'bayes'), ('dialoc', 'i', 'bayes')])
def test_forward_shapes_and_turn_by_turn_equivalence(arch, mode, accumulate):
    """Check one heatmap per turn, and that stepping by hand gives the same beliefs."""
    model = build_model(replace(TEST.model, arch=arch, mode=mode,
                                accumulate=accumulate)).eval()
    maps, texts, masks = _inputs(model)
    with torch.no_grad():
        out = model(maps, texts, masks)
        assert out.shape[:2] == (2, 3) and torch.isfinite(out).all()
        encoded = model.encode_map(maps)
        state = model.initial_state(encoded)
        for t in range(3):
            state = model.step(encoded, state, texts[:, t], masks[:, t])
            assert torch.allclose(model.heatmap(state), out[:, t], atol=1e-5)


def test_cross_attention_masks_padding_as_key_padding_mask_does():
    """Check the fusion's padding mask gives key_padding_mask's outputs and gradients."""
    from dialoc_ros.model.dialoc import FusionBlock

    torch.manual_seed(0)
    block = FusionBlock(32, 4, 2.0, 0.0)
    for batch in (1, 5):
        state, text = torch.randn(batch, 12, 32), torch.randn(batch, 9, 32)
        mask = torch.arange(9)[None] < torch.randint(1, 10, (batch, 1))
        x = block.norm_cross(state)
        ours = block.cross_attn(x, text, text, attn_mask=block.padding_mask(x, mask),
                                need_weights=False)[0]
        theirs = block.cross_attn(x, text, text, key_padding_mask=~mask, need_weights=False)[0]
        assert torch.equal(ours, theirs)
        grads = [torch.autograd.grad(out.sum(), block.cross_attn.in_proj_weight,
                                     retain_graph=True)[0] for out in (ours, theirs)]
        assert torch.equal(*grads)


def test_a_turn_does_not_load_symbolic_shapes():
    """Check a model's turn leaves sympy unimported (torch's shape checks load it, 30 MB)."""
    import subprocess
    import sys

    code = ('import sys, torch\n'
            'from dialoc_ros.model.config import preset\n'
            'from dialoc_ros.model.factory import build_model\n'
            'model = build_model(preset("test").model).eval()\n'
            'with torch.no_grad():\n'
            '    v = model.encode(torch.zeros(2, 3, *model.input_hw))\n'
            '    mask = torch.arange(7)[None] < torch.tensor([[7], [3]])\n'
            '    model.step(v, model.initial_state(v), torch.randn(2, 7, 384), mask)\n'
            'print("sympy" in sys.modules)\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-1] == 'False'


def test_dialoc_state_updates_follow_the_paper():
    """Check S_0 = 1 and Phi(V * S) for DiaLoc-e, S_0 = V and Phi(S) for DiaLoc-i."""
    e = build_model(replace(TEST.model, mode='e')).eval()
    maps, texts, masks = _inputs(e)
    with torch.no_grad():
        v = e.encode_map(maps)
        assert torch.equal(e.initial_state(v), torch.ones_like(v))
        s1 = e.step(v, e.initial_state(v), texts[:, 0], masks[:, 0])
        i = build_model(replace(TEST.model, mode='i')).eval()
        i.load_state_dict(e.state_dict())
        assert torch.equal(i.initial_state(v), v)
        # With S_0 = 1, DiaLoc-e's first step sees V, exactly as DiaLoc-i's.
        assert torch.allclose(s1, i.step(v, i.initial_state(v), texts[:, 0], masks[:, 0]),
                              atol=1e-6)
        s2e = e.step(v, s1, texts[:, 1], masks[:, 1])
        s2i = i.step(v, s1, texts[:, 1], masks[:, 1])
        assert not torch.allclose(s2e, s2i), 'e multiplies by V again, i does not'
    assert v.shape[1] == (TEST.model.map_size // 16) ** 2, 'class token dropped'


def test_bayes_accumulation_adds_each_turns_evidence():
    """Check accumulate='bayes': B_t = motion(B_{t-1}) + E_t, with E_t DiaLoc-e's head on S_t."""
    model = build_model(replace(TEST.model, accumulate='bayes', motion_kernel=3)).eval()
    maps, texts, masks = _inputs(model)
    with torch.no_grad():
        v = model.encode_map(maps)
        s0, b0 = model.initial_state(v)
        assert torch.equal(s0, torch.ones_like(v)) and not b0.any()
        s1, b1 = model.step(v, (s0, b0), texts[:, 0], masks[:, 0])
        evidence = model.head(s1, model.vit.patch_embed.grid_size)
        centred0 = b0 - b0.flatten(1).logsumexp(-1)[:, None, None]
        keep = torch.sigmoid(torch.tensor(4.0))          # the untrained gate: keep ~ 0.98
        assert torch.allclose(b1, keep * centred0 + evidence, atol=1e-4)
        s2, b2 = model.step(v, (s1, b1), texts[:, 1], masks[:, 1])
        centred1 = b1 - b1.flatten(1).logsumexp(-1)[:, None, None]
        e2 = model.head(s2, model.vit.patch_embed.grid_size)
        spread = torch.sigmoid(torch.tensor(-4.0))
        dilated = torch.nn.functional.max_pool2d(centred1[:, None], 3, 1, 1)[:, 0]
        expected = keep * ((1 - spread) * centred1 + spread * dilated) + e2
        assert torch.allclose(b2, expected, atol=1e-4)
        assert torch.equal(model.heatmap((s2, b2)), b2)
        heatmaps, per_turn = model.run(v, texts[:, :2], masks[:, :2], with_evidence=True)
        assert torch.allclose(per_turn[:, 0], evidence, atol=1e-5)
        assert torch.allclose(per_turn[:, 1], e2, atol=1e-5)
        assert torch.allclose(heatmaps[:, 1], b2, atol=1e-5)
        assert torch.equal(model.run(v, texts[:, :2], masks[:, :2]), heatmaps)
    plain = build_model(TEST.model).eval()
    with torch.no_grad():
        _, none = plain.run(plain.encode_map(maps), texts, masks, with_evidence=True)
    assert none is None, 'only the Bayes filter has per-turn evidence'
    with pytest.raises(ValueError, match="accumulate='bayes' needs"):
        replace(TEST.model, accumulate='bayes', mode='single')


def test_state_input_false_reads_every_turn_from_the_map_alone():
    """Check model.state_input=false: E_t is the turn read from S_0, whatever came before."""
    config = replace(TEST.model, accumulate='bayes', motion_kernel=3)
    alone = build_model(replace(config, state_input=False)).eval()
    through = build_model(config).eval()
    through.load_state_dict(alone.state_dict())      # the same weights: only the input differs
    maps, texts, masks = _inputs(alone)
    with torch.no_grad():
        v = alone.encode_map(maps)
        start = alone.initial_state(v)
        read_alone = alone.step_evidence(v, start, texts[:, 1], masks[:, 1])[1]
        after_one = alone.step(v, start, texts[:, 0], masks[:, 0])
        second, e2 = alone.step_evidence(v, after_one, texts[:, 1], masks[:, 1])
        assert torch.equal(e2, read_alone)
        moved = alone.motion(after_one[1], alone.text_proj(texts[:, 1]), masks[:, 1])
        assert torch.allclose(second[1], moved + e2, atol=1e-5)
        # Through the state (DiaLoc-e as the paper has it) the second turn reads otherwise.
        _, e2_through = through.step_evidence(v, through.step(v, start, texts[:, 0], masks[:, 0]),
                                              texts[:, 1], masks[:, 1])
        assert not torch.allclose(e2_through, read_alone, atol=1e-4)
        # The first turn reads V either way.
        assert torch.equal(through.step_evidence(v, start, texts[:, 0], masks[:, 0])[1],
                           alone.step_evidence(v, start, texts[:, 0], masks[:, 0])[1])
    # The same weights either way: train.init starts such a run from any Bayes DiaLoc-e.
    assert checkpoint.arch_differences(config, replace(config, state_input=False)) == []
    with pytest.raises(ValueError, match='state_input=false needs'):
        replace(TEST.model, state_input=False)               # the state-read heatmap
    with pytest.raises(ValueError, match='state_input=false needs'):
        replace(config, state_input=False, plain_map=True)


def test_text_changes_the_belief():
    """Check the turn's text reaches the heatmap through the cross-attention."""
    model = build_model(TEST.model).eval()
    maps, texts, masks = _inputs(model)
    with torch.no_grad():
        a = model(maps, texts, masks)
        b = model(maps, texts + 1.0, masks)
    assert not torch.allclose(a, b)


def test_checkpoint_round_trip(tmp_path):
    """Check save/load gives the same outputs and carries the config and versions."""
    config = replace(TEST, model=replace(TEST.model, fusion_depth=2))
    model = build_model(config.model).eval()
    path = tmp_path / 'm.pt'
    checkpoint.save(path, model, config, epoch=3)
    loaded, loaded_config, meta = checkpoint.load(path)
    assert loaded_config == config
    assert meta['epoch'] == 3 and meta['versions']['torch'] == torch.__version__
    maps, texts, masks = _inputs(model)
    with torch.no_grad():
        assert torch.equal(model(maps, texts, masks), loaded(maps, texts, masks))


def test_checkpoint_errors_name_the_file(tmp_path):
    """Check missing, corrupt, foreign and mismatched checkpoints fail clearly."""
    with pytest.raises(checkpoint.CheckpointError, match='file not found'):
        checkpoint.load(tmp_path / 'none.pt')
    bad = tmp_path / 'bad.pt'
    bad.write_bytes(b'not a checkpoint')
    with pytest.raises(checkpoint.CheckpointError, match='bad.pt: not a readable'):
        checkpoint.load(bad)
    foreign = tmp_path / 'foreign.pt'
    torch.save({'weights': torch.zeros(2)}, foreign)
    with pytest.raises(checkpoint.CheckpointError, match='not a dialoc_ros checkpoint'):
        checkpoint.load(foreign)
    path = tmp_path / 'e.pt'
    checkpoint.save(path, build_model(TEST.model), TEST)
    other = replace(TEST.model, arch='lingunet', fusion_depth=3)
    with pytest.raises(checkpoint.CheckpointError, match=r"arch: 'dialoc' vs 'lingunet'"):
        checkpoint.load(path, expected=other)
    # Weights that do not fit the declared architecture (edited config).
    payload = torch.load(path, weights_only=True)
    payload['config']['model']['fusion_depth'] = 3
    torch.save(payload, tmp_path / 'edited.pt')
    with pytest.raises(checkpoint.CheckpointError, match='do not fit'):
        checkpoint.load(tmp_path / 'edited.pt')


def test_vit_weights_load_from_a_local_file(tmp_path):
    """Check model.vit_weights loads a timm state dict (and refuses another variant's)."""
    source = build_model(TEST.model)
    path = tmp_path / 'vit.pth'
    torch.save(source.vit.state_dict(), path)
    target = build_model(replace(TEST.model, vit_weights=str(path)))
    for (k, a), b in zip(source.vit.state_dict().items(), target.vit.state_dict().values()):
        assert torch.equal(a, b), k
    torch.save({'blocks.0.norm1.weight': torch.ones(192)}, tmp_path / 'partial.pth')
    with pytest.raises(ValueError, match='lacks'):
        build_model(replace(TEST.model, vit_weights=str(tmp_path / 'partial.pth')))
    with pytest.raises(FileNotFoundError, match='vit_weights'):
        build_model(replace(TEST.model, vit_weights=str(tmp_path / 'missing.pth')))


@pytest.mark.parametrize('stem', ['conv', 'resnet'])
def test_conv_stems_keep_the_token_grid(tmp_path, stem):
    """Check the conv and ResNet stems give the patch grid, and load ViT weights but the stem."""
    patch = build_model(TEST.model).eval()
    conv = build_model(replace(TEST.model, vit_stem=stem)).eval()
    maps, texts, masks = _inputs(conv)
    with torch.no_grad():
        assert conv.encode_map(maps).shape == patch.encode_map(maps).shape
        assert conv(maps, texts, masks).shape == patch(maps, texts, masks).shape
    path = tmp_path / 'vit.pth'
    torch.save(patch.vit.state_dict(), path)
    loaded = build_model(replace(TEST.model, vit_stem=stem, vit_weights=str(path)))
    assert torch.equal(loaded.vit.blocks[0].attn.qkv.weight, patch.vit.blocks[0].attn.qkv.weight)
    saved = tmp_path / 'patch.pt'
    checkpoint.save(saved, patch, TEST)
    with pytest.raises(checkpoint.CheckpointError, match='vit_stem'):
        checkpoint.load(saved, expected=replace(TEST.model, vit_stem=stem))
    with pytest.raises(ValueError, match='vit_stem'):
        replace(TEST.model, vit_stem='hybrid')
    # LingUNet has no ViT: its stem setting does not stand between a checkpoint and a config.
    lingunet = replace(TEST.model, arch='lingunet')
    assert checkpoint.arch_differences(lingunet, replace(lingunet, vit_stem='conv')) == []
    assert checkpoint.arch_differences(TEST.model, replace(TEST.model, lingunet_lstm=7)) == []


def test_wide_map_keeps_its_aspect(tmp_path):
    """Check model.map_width: a G x G' token grid, a 4G x 4G' heatmap, square weights load."""
    wide = build_model(replace(TEST.model, map_width=96, vit_stem='conv')).eval()
    assert wide.input_hw == (64, 96)
    maps, texts, masks = _inputs(wide)
    with torch.no_grad():
        assert wide.encode_map(maps).shape[1] == 4 * 6
        assert wide(maps, texts, masks).shape == (2, 3, 16, 24)
    square = build_model(TEST.model)
    path = tmp_path / 'vit.pth'
    torch.save(square.vit.state_dict(), path)
    loaded = build_model(replace(TEST.model, map_width=96, vit_weights=str(path)))
    assert loaded.vit.pos_embed.shape[1] == 1 + 4 * 6, 'position embedding resampled'
    saved = tmp_path / 'square.pt'
    checkpoint.save(saved, square, TEST)
    with pytest.raises(checkpoint.CheckpointError, match='map_width'):
        checkpoint.load(saved, expected=replace(TEST.model, map_width=96))
    with pytest.raises(ValueError, match='map_width'):
        replace(TEST.model, map_width=100)


def test_detail_stem_reads_twice_the_map_and_starts_as_the_plain_stem(tmp_path):
    """
    Check model.map_detail=2: a map of twice the rows and columns, the same tokens and heatmap.

    Loaded from a plain conv stem's weights it computes what that stem does on the map averaged
    2 x 2; a training step then reaches the detail branch; bad settings are refused.
    """
    import torch.nn.functional as F

    conv = replace(TEST.model, vit_stem='conv')
    plain = build_model(conv).eval()
    path = tmp_path / 'vit.pth'
    torch.save(plain.vit.state_dict(), path)
    detail = build_model(replace(conv, map_detail=2, vit_weights=str(path))).eval()
    assert detail.input_hw == (128, 128) and plain.input_hw == (64, 64)
    maps, texts, masks = _inputs(detail)
    with torch.no_grad():
        assert torch.allclose(detail.encode_map(maps), plain.encode_map(F.avg_pool2d(maps, 2)),
                              atol=1e-5)
        assert detail(maps, texts, masks).shape == plain(F.avg_pool2d(maps, 2), texts,
                                                         masks).shape
    detail.train()
    opt = torch.optim.SGD(detail.parameters(), lr=0.1)
    for _ in range(2):             # the first step opens the zero weights, the second the branch
        opt.zero_grad()
        detail(maps, texts, masks).square().mean().backward()
        opt.step()
    first = detail.vit.patch_embed.proj.detail[0].weight
    assert first.grad is not None and first.grad.abs().sum() > 0
    saved = tmp_path / 'detail.pt'
    checkpoint.save(saved, detail, Config(model=replace(conv, map_detail=2), train=TEST.train))
    again, _, _ = checkpoint.load(saved)
    assert torch.equal(again.vit.patch_embed.proj.detail[0].weight, first)
    with pytest.raises(checkpoint.CheckpointError, match='map_detail'):
        checkpoint.load(saved, expected=conv)
    with pytest.raises(ValueError, match='map_detail'):
        replace(conv, map_detail=3)
    with pytest.raises(ValueError, match='map_detail=2 needs'):
        replace(TEST.model, vit_stem='patch', map_detail=2)


def test_vit_drop_path_is_training_only():
    """Check model.vit_drop_path: stochastic depth while training, deterministic in eval."""
    torch.manual_seed(0)
    model = build_model(replace(TEST.model, vit_depth=2, vit_drop_path=0.5))
    maps = torch.randn(4, 3, 64, 64)
    with torch.no_grad():
        assert not torch.equal(model.encode_map(maps), model.encode_map(maps))
        model.eval()
        assert torch.equal(model.encode_map(maps), model.encode_map(maps))
    with pytest.raises(ValueError, match='vit_drop_path'):
        replace(TEST.model, vit_drop_path=1.0)


def test_text_encoder_and_cache(text_encoder, tmp_path):
    """Check MiniLM encodes offline, truncates at N tokens, and the cache round-trips."""
    features, mask = text_encoder(['Locator: hi\nObserver: a red sofa', 'word ' * 300], 100)
    assert features.shape[0] == 2 and features.shape[2] == 384
    assert mask[1].sum() == 100 and mask[0].sum() < 20
    cache = TextCache(text_encoder, tmp_path / 'c.pt')
    cache.fill(['a blue bed', 'a green plant'], 100, progress=False)
    again = TextCache(text_encoder, tmp_path / 'c.pt')
    assert torch.equal(again.get('a blue bed', 100), cache.get('a blue bed', 100))
    assert not list(tmp_path.glob('*.tmp'))
    padded, m = pad_features([cache.get('a blue bed', 100), cache.get('a green plant', 100)])
    lengths = [len(cache.get('a blue bed', 100)), len(cache.get('a green plant', 100))]
    assert padded.shape[0] == 2 and m.sum(1).tolist() == lengths


def test_two_writers_of_one_file_both_finish(tmp_path, monkeypatch):
    """Check a file written by a second writer while the first is mid-write: both end, no tmp."""
    from dialoc_ros.model import saving

    save = torch.save
    nested = []

    def save_and_interleave(payload, where):
        save(payload, where)
        if not nested:                   # the other writer writes and renames meanwhile
            nested.append(True)
            saving.write_atomic(tmp_path / 'c.pt', {'writer': 2})

    monkeypatch.setattr(saving.torch, 'save', save_and_interleave)
    saving.write_atomic(tmp_path / 'c.pt', {'writer': 1})
    assert torch.load(tmp_path / 'c.pt') == {'writer': 1}
    assert not list(tmp_path.glob('*.tmp'))


def test_a_broken_text_cache_is_said_and_made_again(text_encoder, tmp_path, capsys):
    """Check a cut-off cache file gives one line and is encoded afresh, not a crash."""
    path = tmp_path / 'c.pt'
    TextCache(text_encoder, path).fill(['a blue bed', 'a green plant'], 100, progress=False)
    path.write_bytes(path.read_bytes()[:100])          # a run killed while writing it
    cache = TextCache(text_encoder, path)
    line = capsys.readouterr().out
    assert line.count('\n') == 1 and f'text cache {path}: not readable' in line
    assert not cache.entries
    cache.fill(['a blue bed'], 100, progress=False)
    assert TextCache(text_encoder, path).get('a blue bed', 100).shape[1] == 384


def test_text_encoder_single_turn_matches_transformers(text_encoder):
    """Check the lean one-turn pass gives transformers' BertModel features, truncation too."""
    assert text_encoder._lean is not None
    for text, limit in (('Locator: hi\nObserver: a red sofa on my left', 100),
                        ('word ' * 300, 40)):
        features, mask = text_encoder([text], limit)
        batch = text_encoder.tokenizer([text], truncation=True, max_length=limit,
                                       return_tensors='pt')
        with torch.no_grad():
            ref = text_encoder.model(**batch).last_hidden_state
        assert features.shape == ref.shape and bool(mask.all())
        assert torch.allclose(features, ref, atol=1e-4), float((features - ref).abs().max())
        pair, _ = text_encoder([text, 'a blue bed'], limit)   # a batch: transformers' own pass
        assert torch.allclose(pair[0, :features.shape[1]], ref[0], atol=1e-4)


def test_text_layers_keep_the_encoders_first_layers(text_encoder):
    """Check model.text_layers=N gives layer N's features, on both passes, and its errors."""
    from dialoc_ros.model.text import TextEncoder

    short = TextEncoder(layers=2)
    assert (short.layers, short.full_layers, text_encoder.layers) == (2, 6, 6)
    text = 'Locator: what do you see?\nObserver: a red bed and a plant on my left'
    batch = text_encoder.tokenizer([text], return_tensors='pt')
    with torch.no_grad():
        layer_2 = text_encoder.model(**batch, output_hidden_states=True).hidden_states[2]
    one, _ = short([text], 100)                          # the lean one-turn pass
    pair, _ = short([text, 'a blue bed'], 100)           # transformers' batched pass
    assert torch.allclose(one, layer_2, atol=1e-4)
    assert torch.allclose(pair[0, :one.shape[1]], layer_2[0], atol=1e-4)
    assert not torch.allclose(one, text_encoder([text], 100)[0], atol=1e-2)
    # The features' identity names the layers, so no cache mixes them up.
    assert short.fingerprint != text_encoder.fingerprint
    assert text_encoder.gives('', 0) and text_encoder.gives('', 6)
    assert short.gives('', 2) and not short.gives('', 0) and not text_encoder.gives('', 2)
    with pytest.raises(ValueError, match=r'model.text_layers=7: .* has 6 layers'):
        TextEncoder(layers=7)
    with pytest.raises(ValueError, match='model.text_layers must be 0'):
        replace(TEST.model, text_layers=-1)


def test_text_encoder_path_errors(tmp_path):
    """Check a text encoder folder without a model fails with the path and what to do."""
    from dialoc_ros.model.text import resolve_text_encoder

    with pytest.raises(FileNotFoundError, match='config.json'):
        resolve_text_encoder(str(tmp_path))


def test_config_overrides_and_presets():
    """Check --set overrides, their errors, and the presets' key settings."""
    c = override(TEST, ['train.epochs=4', 'model.mode=i', 'train.bf16=false',
                        'train.crop_scale=0.5,1.0'])
    assert c.train.epochs == 4 and c.model.mode == 'i' and c.train.crop_scale == (0.5, 1.0)
    assert Config.from_dict(c.to_dict()) == c
    with pytest.raises(ValueError, match='no setting'):
        override(TEST, ['train.nope=1'])
    with pytest.raises(ValueError, match='section.name=value'):
        override(TEST, ['epochs=1'])
    with pytest.raises(ValueError, match='model.mode'):
        override(TEST, ['model.mode=x'])
    # Settings checked together are set together; either alone is refused.
    size = TEST.model.map_size + 64
    c = override(TEST, [f'model.map_size={size}', f'model.heatmap_size={size // 4}'])
    assert c.model.input_hw == (size, size) and c.model.cell_hw == (size // 4, size // 4)
    with pytest.raises(ValueError, match='heatmap_size must be 4x'):
        override(TEST, [f'model.map_size={size}'])
    assert override(TEST, ['train.epochs=2', 'train.epochs=5']).train.epochs == 5
    paper = preset('paper')
    assert paper.model.vit == 'vit_base_patch16_224' and paper.model.fusion_depth == 3
    assert paper.train.batch_size == 16 and paper.train.epochs == 30 and paper.train.lr == 2e-5
    assert preset('tiny-cpu').train.map_style == 'mixed'


@pytest.mark.parametrize('stem', ['patch', 'conv', 'detail'])
def test_own_vit_is_timms(stem):
    """Check dialoc's ViT has timm's parameter names and gives timm's tokens, every stem."""
    import timm

    from dialoc_ros.model.dialoc import conv_stem, DetailStem
    from dialoc_ros.model.vit import VisionTransformer

    torch.manual_seed(0)
    theirs = timm.create_model('vit_tiny_patch16_224', pretrained=False, num_classes=0,
                               img_size=(64, 96), depth=2)
    ours = VisionTransformer('vit_tiny_patch16_224', (64, 96), 2)
    size = (64, 96)
    for vit in (theirs, ours):
        if stem == 'conv':
            vit.patch_embed.proj = conv_stem(192)
        elif stem == 'detail':
            vit.patch_embed.proj = DetailStem(conv_stem(192))
            vit.patch_embed.strict_img_size = False
            size = (128, 192)
    assert list(ours.state_dict()) == list(theirs.state_dict())
    ours.load_state_dict(theirs.state_dict())
    maps = torch.randn(2, 3, *size)
    with torch.no_grad():
        assert torch.allclose(ours.eval().forward_features(maps),
                              theirs.eval().forward_features(maps), atol=1e-6)
    assert ours.patch_embed.grid_size == theirs.patch_embed.grid_size == (4, 6)
    assert ours.num_prefix_tokens == theirs.num_prefix_tokens and ours.embed_dim == 192
    if stem == 'patch':
        with pytest.raises(ValueError, match='input 64 x 64, the model takes 64 x 96'):
            ours.forward_features(torch.randn(1, 3, 64, 64))
