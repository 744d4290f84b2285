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

"""
Checkpoints: the weights with the full config and the library versions that made them.

``default`` names the checkpoint bundled in the package (``dialoc_ros/checkpoints/``).
Loading checks the file, the format, and that the weights fit the architecture the file
declares; asking for one architecture and getting another is an error that says which fields
differ. The resume file of a training run (``RUN/last.pt``, :func:`save_resume`) is a
checkpoint too, with the same format tag and versions, plus the optimiser, the scheduler and
where training stood.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
import platform
from typing import Any

from dialoc_ros.model.base import TurnByTurn
from dialoc_ros.model.config import Config, ModelConfig
from dialoc_ros.model.factory import build_model
from dialoc_ros.model.saving import (  # noqa: F401 (this module's names too)
    BUNDLED, CheckpointError, load_file, resolve, write_atomic)
import torch

FORMAT = 'dialoc_ros.checkpoint/1'
# Fields that make weights incompatible (or, for text_layers, the features they read); the
# rest (weights file, dropout) may differ.
ARCH_FIELDS = ('arch', 'mode', 'vit', 'vit_depth', 'vit_stem', 'map_size', 'map_width',
               'map_detail', 'text_dim', 'text_layers', 'fusion_depth', 'fusion_heads',
               'fusion_mlp_ratio', 'heatmap_size', 'head_channels', 'accumulate', 'motion_kernel',
               'plain_map', 'room_facts', 'room_pool', 'room_types', 'room_objects',
               'room_head', 'lidar_readers', 'lingunet_map_hw', 'lingunet_channels',
               'lingunet_lstm')


DIALOC_ONLY = ('vit', 'vit_depth', 'vit_stem', 'map_size', 'map_width', 'map_detail',
               'fusion_depth', 'fusion_heads', 'fusion_mlp_ratio', 'heatmap_size', 'head_channels',
               'accumulate', 'motion_kernel', 'plain_map', 'room_facts', 'room_pool',
               'room_types', 'room_objects', 'room_head', 'lidar_readers')
LINGUNET_ONLY = ('lingunet_map_hw', 'lingunet_channels', 'lingunet_lstm')


def versions() -> dict[str, str]:
    """Versions of the libraries that shape the weights."""
    import timm
    import transformers

    return {'torch': str(torch.__version__), 'timm': str(timm.__version__),
            'transformers': str(transformers.__version__),
            'python': platform.python_version()}


def without_weight_files(model: ModelConfig) -> ModelConfig:
    """
    Return ``model`` without the weight files it was built from (the ViT's, the readers').

    A checkpoint holds those weights already, and the files need not exist where it is loaded.
    """
    from dataclasses import replace

    return replace(model, vit_weights='', room_reader='', room_object_reader='',
                   lidar_room_reader='', lidar_object_reader='')


def save(path: Path, model: TurnByTurn, config: Config, **extra: Any) -> None:
    """Write ``model``'s weights with ``config``, the versions, and ``extra`` (metrics, epoch)."""
    save_state(path, {k: v.detach().cpu() for k, v in model.state_dict().items()}, config,
               **extra)


def save_state(path: Path, state: dict[str, torch.Tensor], config: Config,
               **extra: Any) -> None:
    """Write a state dict as a checkpoint of ``config``'s model (see :func:`save`)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, {'format': FORMAT, 'config': config.to_dict(), 'versions': versions(),
                        'model': state, **extra})


def read(path: str | Path) -> dict[str, Any]:
    """Read a checkpoint file and check its format; returns the raw payload."""
    path = resolve(path)
    payload = load_file(path)
    if not isinstance(payload, dict) or payload.get('format') != FORMAT:
        raise CheckpointError(f'checkpoint {path}: not a dialoc_ros checkpoint (expected '
                              f'format {FORMAT!r})')
    return payload


def _config(payload: dict[str, Any], path: Path) -> Config:
    """Return the config of a payload already read from ``path``."""
    try:
        return Config.from_dict(payload['config'])
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f'checkpoint {path}: its config is invalid ({e})') from None


def config_of(path: str | Path) -> Config:
    """Return the config stored in a checkpoint."""
    return _config(read(path), resolve(path))


def arch_differences(a: ModelConfig, b: ModelConfig) -> list[str]:
    """Describe the architecture fields where ``a`` and ``b`` differ (those the arch uses)."""
    da, db = asdict(a), asdict(b)
    unused = LINGUNET_ONLY if a.arch == b.arch == 'dialoc' else \
        DIALOC_ONLY if a.arch == b.arch == 'lingunet' else ()
    return [f'{k}: {da[k]!r} vs {db[k]!r}' for k in ARCH_FIELDS
            if da[k] != db[k] and k not in unused]


def check_architecture(path: str | Path, saved: ModelConfig, expected: ModelConfig) -> None:
    """Raise a CheckpointError naming ``path`` if ``saved`` is not ``expected``'s architecture."""
    diff = arch_differences(saved, expected)
    if diff:
        raise CheckpointError(f'checkpoint {resolve(path)}: saved for another architecture '
                              f'({"; ".join(diff)}; checkpoint vs expected)')


def load(path: str | Path, expected: ModelConfig | None = None,
         device: str | torch.device = 'cpu', oracle: bool = False
         ) -> tuple[TurnByTurn, Config, dict[str, Any]]:
    """
    Build the model a checkpoint declares and load its weights.

    With ``expected``, the checkpoint's architecture must match it. A checkpoint trained with
    ``train.oracle_map_facts`` or ``train.oracle_turn_facts`` is refused unless ``oracle``
    (their scoring script): without the generator's facts it is not the model it was trained
    as. Returns (model in eval mode, config, payload without the weights).
    """
    path = resolve(path)
    payload = read(path)                       # the file is read once
    config = _config(payload, path)
    handed = config.train.oracle_facts
    if handed and not oracle:
        raise CheckpointError(f"checkpoint {path}: trained with the generator's facts as an "
                              f'input (train.{handed[0]}, a diagnostic), so it cannot localize '
                              'from a map and a dialog alone; score it with '
                              'scripts/oracle_map_facts.py')
    if expected is not None:
        check_architecture(path, config.model, expected)
    model = build_model(without_weight_files(config.model))
    try:
        result = model.load_state_dict(payload['model'], strict=False)
    except RuntimeError as e:          # shapes that do not fit
        first = str(e).strip().splitlines()[1:2] or [str(e)[:200]]
        raise CheckpointError(f'checkpoint {path}: weights do not fit its declared '
                              f'architecture ({first[0].strip()})') from None
    if result.missing_keys or result.unexpected_keys:
        keys = (result.missing_keys or result.unexpected_keys)[:3]
        raise CheckpointError(f'checkpoint {path}: weights do not fit its declared '
                              f'architecture ({len(result.missing_keys)} missing, '
                              f'{len(result.unexpected_keys)} unexpected, e.g. {keys})')
    model.to(device).eval()
    meta = {k: v for k, v in payload.items() if k != 'model'}
    # The fact filter's turn reader, where the checkpoint carries one and weighs it: an
    # attribute, not a module of the model (its weights are not the model's).
    reader = None
    if config.model.fact_weight:
        from dialoc_ros.model.fact_filter import reader_of

        try:
            reader = reader_of(meta, str(path))
        except (ValueError, KeyError, RuntimeError) as e:
            raise CheckpointError(f'checkpoint {path}: its turn reader does not load ({e})') \
                from None
        if reader is None:
            raise CheckpointError(f'checkpoint {path}: model.fact_weight is '
                                  f'{config.model.fact_weight} but it carries no turn reader '
                                  '(scripts/add_fact_filter.py adds one)')
    object.__setattr__(model, 'fact_reader', reader)
    return model, config, meta


def save_resume(path: Path, model: TurnByTurn, config: Config, optimizer: Any, scheduler: Any,
                epoch: int, best: float, step: int, **extra: Any) -> None:
    """
    Write a training run's resume file (``RUN/last.pt``): a checkpoint with the run's state.

    It has the checkpoints' format tag, config and versions, so :func:`load` reads it as a
    model too; ``epoch`` is the last one finished (0-based), ``best`` the best selection
    score so far and ``step`` the optimiser steps taken; ``extra`` is other training state (an
    auxiliary read-out's weights).
    """
    save(path, model, config, resume=True, optimizer=optimizer.state_dict(),
         scheduler=scheduler.state_dict(), epoch=epoch, best=best, step=step, **extra)


def load_resume(path: str | Path, expected: ModelConfig) -> dict[str, Any]:
    """
    Read a resume file written by :func:`save_resume` for a run of architecture ``expected``.

    Returns the payload: ``model``, ``optimizer`` and ``scheduler`` state dicts, ``epoch``,
    ``best``, ``step``, ``config`` and ``versions``. A resume file from before the format tag
    (config, model, optimizer, scheduler, epoch, best, step only) is read too. Another
    architecture, or a file that is not a resume file, is a CheckpointError.
    """
    path = Path(path)
    payload = load_file(path)
    legacy = isinstance(payload, dict) and 'format' not in payload and 'optimizer' in payload
    if not legacy:
        payload = read(path)
        if not payload.get('resume'):
            raise CheckpointError(f'checkpoint {path}: a model checkpoint, not a resume file '
                                  '(no optimiser state)')
    missing = [k for k in ('model', 'optimizer', 'scheduler', 'epoch', 'best', 'step')
               if k not in payload]
    if missing:
        raise CheckpointError(f'checkpoint {path}: resume file without {", ".join(missing)}')
    diff = arch_differences(_config(payload, path).model, expected)
    if diff:
        raise CheckpointError(f'{path}: cannot resume with another architecture '
                              f'({"; ".join(diff)})')
    return payload


def average(paths: list[str | Path], out: Path) -> dict[str, Any]:
    """
    Write the uniform average of the weights of ``paths`` to ``out`` (a "model soup").

    Averaging only makes sense for fine-tunes of one starting point; this checks what it can:
    the architectures (as :func:`check_architecture`) and the weights' names and shapes agree,
    and the tensors that are not floating point (indices) are equal; a batch norm's counter
    takes the largest, its running statistics are averaged as the weights are. The first
    file's config is kept; ``averaged_from`` records each ingredient (path, epoch, its stored
    selection metrics). Returns that record.
    """
    if len(paths) < 2:
        raise CheckpointError('average: needs at least two checkpoints')
    first = resolve(paths[0])
    payload = read(first)
    config = _config(payload, first)
    total = {k: v.double() if v.is_floating_point() else v for k, v in payload['model'].items()}
    record = [{'path': str(paths[0]), 'epoch': payload.get('epoch'),
               'metrics': payload.get('metrics')}]
    for name in paths[1:]:
        path = resolve(name)
        other = read(path)
        check_architecture(path, _config(other, path).model, config.model)
        state = other['model']
        if state.keys() != total.keys():
            missing = sorted(set(total) ^ set(state))[:3]
            raise CheckpointError(f'checkpoint {path}: its weights are not named as those '
                                  f'of {first} (e.g. {missing})')
        for k, v in state.items():
            if v.shape != total[k].shape:
                raise CheckpointError(f'checkpoint {path}: weight {k} has shape '
                                      f'{tuple(v.shape)}, {first} has {tuple(total[k].shape)}')
            if v.is_floating_point():
                total[k] += v.double()
            elif k.endswith('num_batches_tracked'):       # a batch norm's counter
                total[k] = torch.maximum(total[k], v)
            elif not torch.equal(v, total[k]):
                raise CheckpointError(f'checkpoint {path}: integer weight {k} differs '
                                      f'from that of {first}; cannot average it')
        record.append({'path': str(name), 'epoch': other.get('epoch'),
                       'metrics': other.get('metrics')})
    state = {k: (v / len(paths)).to(payload['model'][k].dtype) if v.is_floating_point() else v
             for k, v in total.items()}
    save_state(Path(out), state, config, averaged_from=record)
    return {'averaged_from': record}
