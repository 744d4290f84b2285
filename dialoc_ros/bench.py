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
``dialoc bench``: what a turn costs, against recomputing the whole dialog, and the node's figures.

Measured on the machine it runs on, with the threads torch uses; prints a table and writes JSON.
- map encoding time (once per map);
- per-turn latency of the incremental update (text encoding, fusion blocks, head) for dialogs of
  1 to 12 turns, against recomputing single-shot over the whole dialog so far at every turn (map
  encoding, the dialog as one text, one fusion pass, head), which a non-iterative model must do;
- the same for the ``paper`` preset's architecture with random weights (timing only);
- the incremental turn and its text encoding at each text precision (fp32, int8), interleaved,
  and int8 in torch beside ONNX Runtime's when the node runs that;
- the node end to end: a turn published to the pose received, over a real rclpy graph, and a
  new map published to the node's word that it took it in;
- a training step of the same architecture (forward, loss, backward, AdamW) at batch 16, with
  the map encoder fine-tuned and frozen (``train.encoder_lr_scale=0``), in fp32 and, on a CPU
  with native bf16, under bf16 autocast;
- evaluation throughput (episodes per second) and the peak resident memory of the process.

:func:`target_rows` holds each figure against issue #41's targets (:data:`TARGETS`), PASS or
MISS.
"""

from __future__ import annotations

import json
from pathlib import Path
import resource
import statistics
import time
from typing import Any, Callable

from dialoc_ros.data.timing import stats_ms
from dialoc_ros.localizer import DEFAULT_RUNTIME, DEFAULT_TEXT_PRECISION, TEXT_PRECISIONS
import numpy as np

TURN = ('Locator: what do you see around you?\nObserver: i am in a bedroom, there is a red bed '
        'and a plant in the corner, the window is on my left')
# Issue #41's targets: figure -> (limit, unit, what is held against it). A figure at or under
# its limit passes (the node's peak RSS must be under 1 GB, counted as 1000 MB).
TARGETS: dict[str, tuple[float, str, str]] = {
    'incremental_turn': (10.0, 'ms', 'incremental turn, median'),
    'node_pose': (15.0, 'ms', 'node, turn to pose, median, default grid'),
    'node_all_outputs': (20.0, 'ms', 'node, turn to every output, median, default grid'),
    'node_all_outputs_large_map': (30.0, 'ms', 'node, turn to every output, median, large map'),
    'node_peak_rss': (1000.0, 'MB', 'node peak RSS'),
    'map_intake': (500.0, 'ms', 'a new map taken in, median'),
}


def _timed(fn: Callable[[], Any], repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        started = time.perf_counter()
        fn()
        out.append(time.perf_counter() - started)
    return out


def bench_model(model, text_encoder, max_turns: int = 12, repeats: int = 5) -> dict[str, Any]:
    """Time map encoding, the incremental turn and single-shot recomputation per dialog length."""
    import torch

    from dialoc_ros.model.data import normalise

    h, w = model.input_hw
    image = normalise(torch.randint(0, 255, (1, 3, h, w), dtype=torch.uint8))
    limits = (model.config.max_turn_tokens, model.config.max_dialog_tokens)
    # A model.room_facts model adds its map's room facts (here none: all cells outside).
    rooms = torch.zeros(1, model.config.room_channels, *model.config.cell_hw, dtype=torch.long)
    with torch.no_grad():
        encode = _timed(lambda: model.encode(image, rooms), repeats)
        encoded = model.encode(image, rooms)
        rows = []
        for length in range(1, max_turns + 1):
            state = model.initial_state(encoded)
            for _ in range(length - 1):
                f, m = text_encoder([TURN], limits[0])
                state = model.step(encoded, state, f, m)

            def incremental(state=state):
                f, m = text_encoder([TURN], limits[0])
                model.heatmap(model.step(encoded, state, f, m))

            def recompute(length=length):
                v = model.encode(image, rooms)
                f, m = text_encoder(['\n'.join([TURN] * length)], limits[1])
                model.heatmap(model.step(v, model.initial_state(v), f, m))
            inc, rec = _timed(incremental, repeats), _timed(recompute, repeats)
            rows.append({'turns': length, 'incremental': stats_ms(inc),
                         'recompute': stats_ms(rec),
                         'ratio': round(statistics.median(rec) / statistics.median(inc), 2)})
        # Where an incremental turn goes: the frozen text encoder, then the state update
        # (fusion, head, Bayes filter) on features already encoded, at the last length.
        f, m = text_encoder([TURN], limits[0])
        parts = {'text_encoding': stats_ms(_timed(lambda: text_encoder([TURN], limits[0]),
                                                  4 * repeats)),
                 'state_update': stats_ms(_timed(
                     lambda: model.heatmap(model.step(encoded, state, f, m)), 4 * repeats)),
                 'text_layers': int(getattr(text_encoder, 'layers', 0))}
    return {'map_encoding': stats_ms(encode), 'per_length': rows, 'turn_parts': parts}


def bench_text_precisions(model, encoders: dict[str, Any], max_turns: int = 12,
                          rounds: int = 10, steps: dict[str, str] | None = None
                          ) -> dict[str, Any]:
    """
    Time the incremental turn and its text encoding with each text encoder, interleaved.

    ``encoders`` maps a precision to its :class:`~dialoc_ros.model.text.TextEncoder`;
    ``steps`` maps it to what runs the model's step, 'onnxruntime' (the session's graphs,
    :mod:`~dialoc_ros.model.step_onnx`) or 'torch' (the default). Each
    round times, for every dialog length 1 to ``max_turns`` and every precision in turn, the
    text encoding alone and one whole incremental turn (text, fusion, head), so that a machine
    whose speed drifts slows every precision alike. Each precision's state is built from its own
    features. The medians pool every length and round.
    """
    import torch

    from dialoc_ros.model.data import normalise

    h, w = model.input_hw
    image = normalise(torch.randint(0, 255, (1, 3, h, w), dtype=torch.uint8,
                                    generator=torch.Generator().manual_seed(0)))
    rooms = torch.zeros(1, model.config.room_channels, *model.config.cell_hw, dtype=torch.long)
    limit = model.config.max_turn_tokens
    times: dict[str, dict[str, list[float]]] = {p: {'turn': [], 'text': []} for p in encoders}
    steps = steps or {}
    with torch.no_grad():
        encoded = model.encode(image, rooms)
        stepped = model
        if 'onnxruntime' in steps.values():
            from dialoc_ros.model.step_onnx import onnx_stepped
            from dialoc_ros.model.text import text_cache_dir

            stepped = onnx_stepped(model, encoded, next(iter(encoders.values())).dim,
                                   text_cache_dir())
        models = {p: stepped if steps.get(p) == 'onnxruntime' else model for p in encoders}
        states = {}
        for precision, encoder in encoders.items():
            chain = [model.initial_state(encoded)]
            for _ in range(max_turns - 1):
                f, m = encoder([TURN], limit)
                chain.append(model.step(encoded, chain[-1], f, m))
            states[precision] = chain
            encoder([TURN], limit)                         # warm-up

        def turn(encoder, state, model) -> None:
            f, m = encoder([TURN], limit)
            model.heatmap(model.step(encoded, state, f, m))
        for _ in range(rounds):
            for length in range(max_turns):
                for precision, encoder in encoders.items():
                    times[precision]['text'] += _timed(lambda e=encoder: e([TURN], limit), 1)
                    times[precision]['turn'] += _timed(
                        lambda e=encoder, s=states[precision][length], m=models[precision]:
                        turn(e, s, m), 1)
    step_runtime = 'onnxruntime' if stepped is not model else 'torch'
    return {p: {'incremental': stats_ms(t['turn']), 'text_encoding': stats_ms(t['text']),
                'timings': len(t['turn']), 'runtime': getattr(encoders[p], 'runtime', 'torch'),
                'step_runtime': step_runtime if steps.get(p) == 'onnxruntime' else 'torch'}
            for p, t in times.items()}


def bench_training(model_config, batch: int = 16, turns: int = 4, tokens: int = 24,
                   repeats: int = 3) -> dict[str, Any]:
    """
    Time a training step on random inputs, and count the turn padding.

    The map encoder is fine-tuned, frozen, or frozen with its output cached per map (the
    tiny-cpu-bayes recipe); fp32, and bf16 where the CPU has it natively.

    Each row gives training samples (dialogs) per second at ``turns`` turns. ``padding`` gives
    the turn steps a batch of ``batch`` dialogs costs per dialog under the synthetic
    benchmark's turn-count distribution: padded to the longest of a random batch, or bucketed
    by length (``train.bucket_turns``), where a batch costs its dialogs' mean.
    The model starts from random weights: a checkpoint's ``model.vit_weights`` and room
    readers name the files its weights started from, which a timing does not need (and a bare
    clone does not have).
    """
    import torch

    from dialoc_ros.model.base import bf16_autocast, cpu_has_bf16
    from dialoc_ros.model.checkpoint import without_weight_files
    from dialoc_ros.model.factory import build_model
    from dialoc_ros.model.losses import dialoc_loss, gaussian_target
    from dialoc_ros.model.train import param_groups

    precisions = ['fp32'] + (['bf16'] if cpu_has_bf16() else [])
    rows = []
    for encoder, scale in (('fine-tuned', 1.0), ('frozen', 0.0), ('cached', 0.0)):
        torch.manual_seed(0)
        model = build_model(without_weight_files(model_config)).train()
        optimizer = torch.optim.AdamW(param_groups(model, 1e-4, scale), lr=1e-4)
        maps = torch.randn(batch, 3, *model.input_hw)
        texts = torch.randn(batch, turns, tokens, model_config.text_dim)
        masks = torch.ones(batch, turns, tokens, dtype=torch.bool)
        num_turns = torch.full((batch,), turns)
        centres = torch.rand(batch * turns, 2)
        rooms = torch.zeros(batch, model_config.room_channels, *model_config.cell_hw,
                            dtype=torch.long)
        with torch.no_grad():
            encoded = model.encode_map(maps) if encoder == 'cached' else None
        for precision in precisions:
            def step() -> None:
                with bf16_autocast(precision == 'bf16', torch.device('cpu')):
                    logits = model(maps, texts, masks, rooms=rooms) if encoded is None else \
                        model.run(model.with_rooms(encoded, rooms), texts, masks)
                targets = gaussian_target(centres, torch.full_like(centres, 0.05),
                                          logits.shape[-2:]).view(logits.shape)
                loss, _ = dialoc_loss(logits.float(), targets, num_turns, 1.0, 1.0)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
            step()                                       # warm-up: allocations, AdamW state
            timing = stats_ms(_timed(step, repeats))
            rows.append({'encoder': encoder, 'precision': precision, **timing,
                         'samples_per_s': round(1000.0 * batch / timing['median_ms'], 2)})
    return {'batch': batch, 'turns': turns, 'steps': rows, 'padding': turn_padding(batch)}


def turn_padding(batch: int) -> dict[str, float]:
    """
    Return the expected turn steps per dialog: random batches padded to their longest, or not.

    Under the generator's turn-count distribution (``dialogs.TURN_COUNT_P``), exactly: the
    expected maximum of ``batch`` draws against their mean.
    """
    from dialoc_ros.data.synth.dialogs import TURN_COUNT_P

    counts = sorted(TURN_COUNT_P)
    p = np.array([TURN_COUNT_P[t] for t in counts])
    below = np.cumsum(p) ** batch                        # P(max <= t)
    expected_max = float(sum(t * (b - a) for t, a, b in zip(counts, [0.0, *below[:-1]], below)))
    mean = float(p @ np.array(counts))
    return {'random_batches': round(expected_max, 3), 'bucketed': round(mean, 3),
            'ratio': round(expected_max / mean, 3)}


def benchmark_grid(map_path: Path | str | None = None) -> tuple[np.ndarray, float, tuple]:
    """
    Return the occupancy values (row 0 at the top), resolution and origin the node is timed on.

    Without ``map_path``: a 600 x 400 grid at 5 cm (a 30 m x 20 m floor with walls). With a
    map_server YAML (or an image and its resolution in the YAML): that map.
    """
    if map_path is None:
        values = np.zeros((400, 600), np.int8)
        values[::50, :] = 100
        values[:, ::60] = 100
        return values, 0.05, (0.0, 0.0, 0.0)
    from dialoc_ros.localizer.maps import load_map_file
    from dialoc_ros.ros.bags import occupancy_values

    grid = load_map_file(map_path)
    return occupancy_values(grid.rgb[..., 0]), grid.resolution_m, grid.origin


def first_turn(checkpoint: str) -> dict[str, float]:
    """
    Time a fresh process's first map and first turn: what a caller waits for after a start.

    :func:`first_turn_here` runs in a new Python process (in this one torch's lazily loaded
    parts are loaded already): the first map's intake (it reads one turn to warm the model) and
    the first turn after it, in ms.
    """
    import subprocess
    import sys

    code = ('import json\nfrom dialoc_ros.bench import first_turn_here\n'
            f'print(json.dumps(first_turn_here({checkpoint!r})))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def first_turn_here(checkpoint: str) -> dict[str, float]:
    """Build a session, time its first map (:func:`benchmark_grid`'s) and its first turn."""
    from dialoc_ros.localizer.maps import from_occupancy
    from dialoc_ros.localizer.session import LocalizerSession

    session = LocalizerSession(checkpoint)
    values, resolution, origin = benchmark_grid()
    grid = from_occupancy(values[::-1].ravel(), values.shape[1], values.shape[0], resolution,
                          origin)
    started = time.perf_counter()
    session.set_map(grid)
    mapped = time.perf_counter()
    session.add_turn(TURN)
    done = time.perf_counter()
    return {'first_map_ms': round(1000 * (mapped - started), 1),
            'first_turn_ms': round(1000 * (done - mapped), 2)}


def bench_node(checkpoint: str, turns: int = 200, domain_id: int = 73,
               map_path: Path | str | None = None,
               params: dict[str, Any] | None = None, maps: int = 3) -> dict[str, Any]:
    """
    Time a turn published to its answer, with the node in its own process.

    The node is what ``ros2 run dialoc_ros localizer`` starts; the map is
    :func:`benchmark_grid`'s, and the dialog restarts every 10 turns. Two passes of ``turns``:
    the pose only subscribed (turn to pose), then every output subscribed at default depth
    (turn to the last of its outputs, the full-resolution images included; the subscriber keeps
    freed memory as the node does, :mod:`dialoc_ros.ros.memory`). The node's peak
    resident memory (``VmHWM``) is read from ``/proc``. ``params`` are node parameters (e.g.
    ``{'overlay_max_side': 0}`` for a full-size overlay). First ``maps`` new maps (the map with
    one corner cell changed, then the map itself) are each timed from their publication to the
    node's log line that it encoded them: a new map taken in.
    """
    import tempfile

    from dialoc_ros.ros.conversions import occupancy_grid
    from dialoc_ros.ros.harness import Driver, start_node, stop_node, vm_rss_mb
    from dialoc_ros.ros.memory import keep_freed_memory
    from std_msgs.msg import Header

    # The subscriber here is Python too: like the node, it keeps the megabyte blocks it frees
    # (a subscriber that gives them back spends about 15 ms a turn on a large map refaulting).
    # The setting holds for the rest of this process: bench()'s figures after this one too.
    keep_freed_memory()
    values, resolution, origin = benchmark_grid(map_path)
    driver = Driver(domain_id, '/bench')
    passes = {}
    with tempfile.TemporaryFile('w+') as log:
        proc = start_node(checkpoint, domain_id, '/bench', log, params=params)
        try:
            driver.wait_for_node(proc, 120.0)
            intake = []
            for k in range(max(1, maps)):
                grid = values.copy()
                if k < maps - 1:          # a map the node has not seen: one cell differs
                    grid[-1, -1 - k] = 0 if grid[-1, -1 - k] == 100 else 100
                sent = time.perf_counter()
                driver.publish_map(occupancy_grid(Header(frame_id='map'), grid, resolution,
                                                  origin))
                intake.append(time.perf_counter() - sent)
            for name in ('pose_only', 'all_outputs'):
                if name == 'all_outputs':
                    driver.subscribe_outputs()
                    if not driver.spin_until(driver.outputs_matched, 30.0):
                        raise RuntimeError('the node does not publish every output')
                latencies = []
                for t in range(turns):
                    if t % 10 == 0:
                        driver.reset()
                    n = len(driver.pose_times)
                    counts = dict(driver.output_counts)
                    sent = time.perf_counter()
                    driver.dialog_pub.publish(driver.String(data=TURN))
                    if not driver.spin_until(lambda: len(driver.pose_times) > n and all(
                            driver.output_counts[k] > counts[k] for k in counts), 60.0):
                        raise RuntimeError(f'no answer to benchmark turn {t + 1} ({name})')
                    latencies.append(time.perf_counter() - sent)
                passes[name] = stats_ms(latencies)
            peak = vm_rss_mb(proc.pid, 'VmHWM')
            rss = vm_rss_mb(proc.pid)
        finally:
            driver.close()
            stop_node(proc)
    return {'turns': turns, **passes['pose_only'], 'all_outputs': passes['all_outputs'],
            'map_intake': stats_ms(intake), 'node_peak_rss_mb': peak,
            'map': str(map_path) if map_path else 'synthetic 600 x 400 at 0.05 m',
            'map_cells': [int(values.shape[1]), int(values.shape[0])],
            'node_rss_mb': rss, 'process': 'separate (python -m dialoc_ros.ros.localizer_node)',
            'text_precision': (params or {}).get('text_precision', DEFAULT_TEXT_PRECISION),
            'runtime': (params or {}).get('runtime', DEFAULT_RUNTIME)}


def _episode_map(dataset, scan: str, floor: int, style: str):
    """Build the map of ``floor`` as a bag gives it: an rgb8 floor plan or an OccupancyGrid."""
    from dialoc_ros.data.way import map_to_rgb
    from dialoc_ros.localizer.maps import from_image, from_occupancy
    from dialoc_ros.ros.bags import occupancy_values

    resolution = 1.0 / dataset.px_per_m(scan, floor)
    image = dataset.load_map(scan, floor, style)
    if style == 'floorplan':
        return from_image(map_to_rgb(image), resolution, source=f'{scan} floor {floor}')
    grey = image[..., 0] if image.ndim == 3 else image
    values = occupancy_values(grey)
    return from_occupancy(values[::-1].ravel(), grey.shape[1], grey.shape[0], resolution,
                          (0.0, 0.0, 0.0), source=f'{scan} floor {floor}')


def session_benchmark(session, data: Path | str, split: str = 'valUnseen',
                      map_style: str = 'floorplan', limit: int = 100,
                      progress: bool = False) -> dict[str, Any]:
    """
    Score the localizer session as the node runs it, on a split's episodes (WAY scoring).

    Each episode's floor map goes in as the bags give it, its graph nodes as the waypoints;
    every turn's pose is scored against where the observer was after that turn, the last one
    against the final location (geodesic LE, Acc@k). Each turn's stated confidence is kept with
    whether that turn's pose was within 5 m: the reliability of the confidence.
    """
    from tqdm import tqdm

    from dialoc_ros.data.scoring import Scorer, summarize_errors
    from dialoc_ros.data.way import WayDataset

    dataset = WayDataset(data)
    episodes = [e for e in dataset.episodes(split) if e.final is not None][:limit or None]
    scorer = Scorer(dataset)
    final_errors, turns, free_mass = [], [], []
    current = None
    for e in tqdm(episodes, desc=f'session {map_style}', disable=not progress):
        floor = e.final.floor
        nodes = scorer.nodes(e.scan)
        on_floor = nodes.on_floor(floor)
        if current != (e.scan, floor):
            grid = _episode_map(dataset, e.scan, floor, map_style)
            session.set_map(grid)
            xy = grid.pixels_to_metres(nodes.pixels_xy[on_floor, 0],
                                       nodes.pixels_xy[on_floor, 1])
            session.set_waypoints(xy)
            current = (e.scan, floor)
        session.reset()
        for t, text in enumerate(e.turn_texts()):
            belief = session.add_turn(text)
            i = int(np.argmin(((session.waypoints_xy - belief.pose_xy) ** 2).sum(1)))
            viewpoint = nodes.viewpoints[int(on_floor[i])]
            error = scorer.distance_m(e.scan, e.turn_location(t).viewpoint, viewpoint, split)
            turns.append((round(belief.confidence, 4), bool(error <= 5.0)))
            free_mass.append(belief.free_mass)
        final_errors.append(scorer.distance_m(e.scan, e.final.viewpoint, viewpoint, split))
    return {'split': split, 'map_style': map_style, 'decode': session.decode,
            'free_space_only': session.free_space_only, 'final': summarize_errors(final_errors),
            'belief_on_free_space': round(float(np.mean(free_mass)), 4) if free_mass else None,
            'turns': turns}


def calibration_table(turns: list[tuple[float, bool]], bins: int = 10) -> list[dict[str, Any]]:
    """Bin (stated confidence, within 5 m) pairs: mean confidence and observed Acc@5 per bin."""
    rows = []
    edges = np.linspace(0.0, 1.0, bins + 1)
    conf = np.array([c for c, _ in turns], dtype=float)
    hit = np.array([h for _, h in turns], dtype=float)
    for lo, hi in zip(edges[:-1], edges[1:]):
        inside = (conf >= lo) & ((conf < hi) | (hi == 1.0))
        if inside.any():
            rows.append({'bin': [round(float(lo), 2), round(float(hi), 2)],
                         'turns': int(inside.sum()),
                         'confidence': round(float(conf[inside].mean()), 4),
                         'acc5_pct': round(100.0 * float(hit[inside].mean()), 2)})
    return rows


def plot_calibration(rows: list[dict[str, Any]], path: Path | str, title: str = '') -> None:
    """Draw the reliability plot: stated confidence against observed Acc@5, with the diagonal."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.2, 4.2), dpi=120)
    ax.plot([0, 100], [0, 100], color='grey', linestyle='--', linewidth=1, label='calibrated')
    x = [100 * r['confidence'] for r in rows]
    y = [r['acc5_pct'] for r in rows]
    ax.plot(x, y, marker='o', label='localizer')
    for xi, yi, r in zip(x, y, rows):
        ax.annotate(str(r['turns']), (xi, yi), textcoords='offset points', xytext=(4, -10),
                    fontsize=7)
    ax.set_xlabel('stated confidence (%): belief within 5 m of the pose')
    ax.set_ylabel('observed Acc@5 (%) of those turns')
    ax.set_xlim(0, 100)
    ax.set_ylim(0, 100)
    ax.set_title(title, fontsize=9)
    ax.legend(loc='upper left', fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def bench_session(checkpoint: str, data: Path | str, limit: int = 100, split: str = 'valUnseen',
                  out: Path | None = None, progress: bool = False) -> dict[str, Any]:
    """
    Score the session on both map styles, belief restricted to free space and not.

    The confidence's calibration is taken with the defaults (restricted, floor plans).
    """
    from dialoc_ros.localizer.session import LocalizerSession

    session = LocalizerSession(checkpoint, 'cpu')
    runs = {}
    for style in ('floorplan', 'occupancy'):
        for free in (True, False):
            session.free_space_only = free
            runs[f'{style}/{"free_space" if free else "unrestricted"}'] = session_benchmark(
                session, data, split, style, limit, progress)
    calibration = calibration_table(runs['floorplan/free_space']['turns'])
    figures = {'split': split, 'episodes': runs['floorplan/free_space']['final']['count'],
               'decode': session.decode,
               'runs': {k: {n: v for n, v in r.items() if n != 'turns'} for k, r in runs.items()},
               'confidence_calibration': calibration}
    if out is not None:
        plot_calibration(calibration, out, f'{split}, {figures["episodes"]} episodes, floor plans,'
                         f' decode {session.decode}')
        figures['calibration_plot'] = str(out)
    return figures


def machine() -> dict[str, Any]:
    """Describe what the figures depend on: CPU, cores, torch threads and version, precision."""
    import os
    import platform

    import torch

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    from dialoc_ros.model.base import cpu_has_bf16

    return {'cpu': cpu, 'cores': os.cpu_count(), 'threads': torch.get_num_threads(),
            'torch': torch.__version__, 'bf16': False, 'device': 'cpu',
            'cpu_capability': torch.backends.cpu.get_cpu_capability(),
            'native_bf16': cpu_has_bf16()}


def bench(checkpoint: str = 'default', data: Path | None = None, node_turns: int = 200,
          repeats: int = 5, out: Path | None = None, map_path: Path | None = None
          ) -> dict[str, Any]:
    """Run every measurement and return (and write) the figures."""
    from dataclasses import replace

    import torch

    from dialoc_ros.model import checkpoint as ckpt
    from dialoc_ros.model.factory import build_model
    from dialoc_ros.model.config import preset
    from dialoc_ros.model.ort_graphs import resolve_runtime
    from dialoc_ros.model.text import TextEncoder

    # First, while nothing of this process's runs: a fresh process's first map and turn.
    first = first_turn(str(ckpt.resolve(checkpoint)))
    model, config, _ = ckpt.load(checkpoint)
    encoders = {p: TextEncoder.shared(config.model.text_encoder, layers=config.model.text_layers,
                                      precision=p) for p in TEXT_PRECISIONS}
    if encoders['int8'].runtime != 'torch':
        # The same int8 recipe in torch, timed beside the runtime the node uses.
        encoders['int8, torch'] = TextEncoder.shared(
            config.model.text_encoder, layers=config.model.text_layers, precision='int8',
            runtime='torch')
    # The bundled model's table at the node's text precision; the rest (the paper's
    # architecture, evaluation) in fp32, as dialoc eval and training encode.
    text = encoders['fp32']
    figures: dict[str, Any] = {
        'machine': machine(),
        'checkpoint': str(ckpt.resolve(checkpoint)),
        'bundled': bench_model(model, encoders[DEFAULT_TEXT_PRECISION], repeats=repeats),
        'first_turn': first}
    figures['bundled']['text_precision'] = DEFAULT_TEXT_PRECISION
    figures['bundled']['text_runtime'] = encoders[DEFAULT_TEXT_PRECISION].runtime
    # Each row as a session with that setting runs a turn: the default runtime steps the model
    # in ONNX Runtime (where it can), the torch one in torch.
    step = resolve_runtime(DEFAULT_RUNTIME)
    figures['text_precisions'] = bench_text_precisions(
        model, encoders, rounds=2 * repeats,
        steps={p: 'torch' if p == 'int8, torch' else step for p in encoders})
    paper = preset('paper').model
    # BERT-base is not on this machine: MiniLM stands in for the text encoder, with a
    # projection to the paper's width, so the fusion, head and ViT-B/16 are the paper's.
    paper_model = build_model(replace(paper, text_encoder='', text_dim=text.dim)).eval()
    figures['paper_architecture'] = bench_model(paper_model, text, max_turns=6, repeats=2)
    figures['training_step'] = bench_training(config.model)
    figures['node'] = bench_node(str(ckpt.resolve(checkpoint)), node_turns, map_path=map_path)
    if data is not None:
        plot = Path(out).with_name(Path(out).stem + '_calibration.png') if out else None
        figures['session'] = bench_session(str(ckpt.resolve(checkpoint)), data, out=plot)
        from dialoc_ros.model.evaluate import build_eval_data, predict

        from dialoc_ros.data.way import WayDataset

        dataset = WayDataset(data)
        eval_data = build_eval_data(dataset, 'valUnseen', config, text, 'floorplan', True,
                                    limit=100, progress=False, model=model)
        started = time.perf_counter()
        predict(model, eval_data, torch.device('cpu'), progress=False)
        figures['eval_episodes_per_s'] = round(100 / (time.perf_counter() - started), 2)
    figures['peak_rss_mb'] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    figures['targets'] = target_rows(figures)
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(json.dumps(figures, indent=1) + '\n')
    return figures


def target_rows(figures: dict[str, Any]) -> list[dict[str, Any]]:
    """
    Hold each figure the bench took against its target in :data:`TARGETS`: PASS or MISS.

    The incremental turn is judged at every text precision timed; the node's turn-to-pose and
    every-output targets on the default grid, or, with ``--map``, every output against the
    large map's target (the pose has none there); its peak RSS and the map intake wherever it
    ran. A figure that was not taken gets no row.
    """
    rows = []

    def row(key: str, value: float, label: str = '') -> None:
        limit, unit, what = TARGETS[key]
        ok = value < limit if key == 'node_peak_rss' else value <= limit
        rows.append({'target': key, 'what': what + (f' ({label})' if label else ''),
                     'value': value, 'limit': limit, 'unit': unit,
                     'verdict': 'PASS' if ok else 'MISS'})
    for precision, f in figures.get('text_precisions', {}).items():
        row('incremental_turn', f['incremental']['median_ms'], f'{precision} text')
    node = figures.get('node')
    if node:
        on = f"{node.get('text_precision', '?')} text"
        if str(node.get('map', '')).startswith('synthetic'):
            row('node_pose', node['median_ms'], on)
            if 'all_outputs' in node:
                row('node_all_outputs', node['all_outputs']['median_ms'], on)
        elif 'all_outputs' in node:
            row('node_all_outputs_large_map', node['all_outputs']['median_ms'],
                f'{on}, {node["map"]}')
        row('node_peak_rss', node['node_peak_rss_mb'])
        if 'map_intake' in node:
            row('map_intake', node['map_intake']['median_ms'], node.get('map', ''))
    return rows


def format_targets(rows: list[dict[str, Any]]) -> list[str]:
    """Format the target rows: each figure, its limit and PASS or MISS."""
    lines = ['against the targets of issue #41:'] if rows else []
    for r in rows:
        bound = '<' if r['target'] == 'node_peak_rss' else '<='
        lines.append(f'  {r["verdict"]:<4} {r["what"]}: {r["value"]} {r["unit"]} (target '
                     f'{bound} {r["limit"]:g} {r["unit"]})')
    return lines


def format_bench(figures: dict[str, Any]) -> str:
    """Format the figures as tables."""
    m = figures['machine']
    lines = [f'{m.get("cpu", "?")}, {m.get("cores", "?")} cores; torch {m["torch"]}, '
             f'{m["threads"]} threads, bf16 {m["bf16"]}, {m["device"]}']
    for name in ('bundled', 'paper_architecture'):
        f = figures[name]
        text = f', {f["text_precision"]} text' if 'text_precision' in f else ''
        text += f' ({f["text_runtime"]})' if 'text_runtime' in f else ''
        lines.append(f'{name}{text}: map encoding median {f["map_encoding"]["median_ms"]} ms')
        lines.append(f'  {"turns":>5} {"incremental ms (p95)":>22} {"recompute ms (p95)":>20} '
                     f'{"ratio":>6}')
        for r in f['per_length']:
            lines.append(f'  {r["turns"]:>5} {r["incremental"]["median_ms"]:>12} '
                         f'({r["incremental"]["p95_ms"]:>7}) {r["recompute"]["median_ms"]:>10} '
                         f'({r["recompute"]["p95_ms"]:>7}) {r["ratio"]:>6}')
        parts = f.get('turn_parts')
        if parts:
            lines.append(f'  a turn: text encoding ({parts["text_layers"]} layers) median '
                         f'{parts["text_encoding"]["median_ms"]} ms, state update median '
                         f'{parts["state_update"]["median_ms"]} ms')
    for precision, f in figures.get('text_precisions', {}).items():
        runtime = f' in {f["runtime"]}' if 'runtime' in f else ''
        runtime += f', step in {f["step_runtime"]}' if 'step_runtime' in f else ''
        lines.append(f'incremental turn, {precision} text{runtime} ({f["timings"]} '
                     f'interleaved, every length): median {f["incremental"]["median_ms"]} ms (p95 '
                     f'{f["incremental"]["p95_ms"]}), text encoding median '
                     f'{f["text_encoding"]["median_ms"]} ms')
    t = figures.get('training_step')
    if t:
        lines.append(f'training step of the same architecture, batch {t["batch"]}, '
                     f'{t["turns"]} turns:')
        for r in t['steps']:
            lines.append(f'  map encoder {r["encoder"]:<10} {r["precision"]}: median '
                         f'{r["median_ms"]} ms (p95 {r["p95_ms"]}), {r["samples_per_s"]} '
                         'dialogs/s')
        pad = t['padding']
        lines.append(f'  turn steps per dialog: {pad["random_batches"]} in random batches, '
                     f'{pad["bucketed"]} bucketed by length ({pad["ratio"]}x fewer)')
    n = figures['node']
    lines.append(f'node end to end over {n["turns"]} turns on {n.get("map", "?")}: median '
                 f'{n["median_ms"]} ms, p95 {n["p95_ms"]} ms; node peak RSS '
                 f'{n["node_peak_rss_mb"]} MB')
    if 'all_outputs' in n:
        lines.append(f'  with every output subscribed (turn to its last output): median '
                     f'{n["all_outputs"]["median_ms"]} ms, p95 {n["all_outputs"]["p95_ms"]} ms')
    if 'map_intake' in n:
        lines.append(f'  a new map published to the node taking it in: median '
                     f'{n["map_intake"]["median_ms"]} ms, p95 {n["map_intake"]["p95_ms"]} ms; '
                     f'{n.get("text_precision", "?")} text')
    if 'first_turn' in figures:
        f = figures['first_turn']
        lines.append(f'a fresh process: its first map taken in {f["first_map_ms"]} ms, its first '
                     f'turn {f["first_turn_ms"]} ms')
    if 'session' in figures:
        f = figures['session']
        lines.append(f'localizer session on {f["split"]} ({f["episodes"]} episodes, decode '
                     f'{f["decode"]}): final LE / Acc@5, and belief share on free space')
        for name, r in f['runs'].items():
            final = r['final']
            lines.append(f'  {name:<24} {final["le_m"]:>7} m {final["acc_pct"]["5"]:>7} %   '
                         f'{r["belief_on_free_space"]}')
        lines.append('  confidence calibration (stated -> observed Acc@5, turns): ' + ', '.join(
            f'{100 * r["confidence"]:.0f}->{r["acc5_pct"]:.0f} ({r["turns"]})'
            for r in f['confidence_calibration']))
    if 'eval_episodes_per_s' in figures:
        lines.append(f'evaluation: {figures["eval_episodes_per_s"]} episodes/s')
    lines.append(f'peak resident memory of this process (models, evaluation): '
                 f'{figures["peak_rss_mb"]} MB')
    lines += format_targets(figures.get('targets') or target_rows(figures))
    return '\n'.join(lines)
