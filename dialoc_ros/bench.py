"""
``dialoc bench``: what a turn costs, against recomputing the whole dialog, and the node's figures.

Measured on the machine it runs on, with the threads torch uses; prints a table and writes JSON.
- map encoding time (once per map);
- per-turn latency of the incremental update (text encoding, fusion blocks, head) for dialogs of
  1 to 12 turns, against recomputing single-shot over the whole dialog so far at every turn (map
  encoding, the dialog as one text, one fusion pass, head), which a non-iterative model must do;
- the same for the ``paper`` preset's architecture with random weights (timing only);
- the node end to end: a turn published to the pose received, over a real rclpy graph;
- evaluation throughput (episodes per second) and the peak resident memory of the process.
"""

from __future__ import annotations

import json
from pathlib import Path
import resource
import statistics
import time
from typing import Any, Callable

import numpy as np

TURN = ('Locator: what do you see around you?\nObserver: i am in a bedroom, there is a red bed '
        'and a plant in the corner, the window is on my left')


def _timed(fn: Callable[[], Any], repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        started = time.perf_counter()
        fn()
        out.append(time.perf_counter() - started)
    return out


def _stats_ms(values: list[float]) -> dict[str, float]:
    v = sorted(values)
    return {'median_ms': round(1000 * statistics.median(v), 2),
            'p95_ms': round(1000 * v[max(0, int(0.95 * len(v)) - 1)], 2)}


def bench_model(model, text_encoder, max_turns: int = 12, repeats: int = 5) -> dict[str, Any]:
    """Time map encoding, the incremental turn and single-shot recomputation per dialog length."""
    import torch

    from dialoc_ros.model.data import normalise

    h, w = model.input_hw
    image = normalise(torch.randint(0, 255, (1, 3, h, w), dtype=torch.uint8))
    limits = (model.config.max_turn_tokens, model.config.max_dialog_tokens)
    with torch.no_grad():
        encode = _timed(lambda: model.encode_map(image), repeats)
        encoded = model.encode_map(image)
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
                v = model.encode_map(image)
                f, m = text_encoder(['\n'.join([TURN] * length)], limits[1])
                model.heatmap(model.step(v, model.initial_state(v), f, m))
            inc, rec = _timed(incremental, repeats), _timed(recompute, repeats)
            rows.append({'turns': length, 'incremental': _stats_ms(inc),
                         'recompute': _stats_ms(rec),
                         'ratio': round(statistics.median(rec) / statistics.median(inc), 2)})
    return {'map_encoding': _stats_ms(encode), 'per_length': rows}


def bench_node(checkpoint: str, turns: int = 200) -> dict[str, Any]:
    """Time a turn published to the pose received over a real graph, and the node's memory."""
    import array

    import rclpy
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import OccupancyGrid
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from dialoc_ros.ros.localizer_node import latched_qos, LocalizerNode

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=99)
    executor = SingleThreadedExecutor(context=context)
    node = LocalizerNode(context=context,
                         parameter_overrides=[Parameter('checkpoint', value=checkpoint)])
    probe = rclpy.create_node('bench_probe', context=context)
    received = []
    probe.create_subscription(PoseStamped, '/dialoc_localizer/pose',
                              lambda m: received.append(time.perf_counter()), latched_qos())
    map_pub = probe.create_publisher(OccupancyGrid, 'map', latched_qos())
    dialog = probe.create_publisher(String, 'dialog', QoSProfile(
        depth=50, reliability=ReliabilityPolicy.RELIABLE))
    executor.add_node(node)
    executor.add_node(probe)
    try:
        while dialog.get_subscription_count() == 0:
            executor.spin_once(timeout_sec=0.05)
        grid = OccupancyGrid()
        grid.header.frame_id = 'map'
        grid.info.width, grid.info.height, grid.info.resolution = 600, 400, 0.05
        values = np.zeros((400, 600), np.int8)
        values[::50, :] = 100
        grid.data = array.array('b', values.tobytes())
        map_pub.publish(grid)
        while node.session.map is None:
            executor.spin_once(timeout_sec=0.05)
        latencies = []
        for t in range(turns):
            if t % 10 == 0:
                node.session.reset()
            n = len(received)
            sent = time.perf_counter()
            dialog.publish(String(data=TURN))
            while len(received) == n:
                executor.spin_once(timeout_sec=0.01)
            latencies.append(received[-1] - sent)
    finally:
        node.destroy_node()
        probe.destroy_node()
        executor.shutdown()
        context.try_shutdown()
    return {'turns': turns, **_stats_ms(latencies),
            'peak_rss_mb': round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)}


def bench(checkpoint: str = 'default', data: Path | None = None, node_turns: int = 200,
          repeats: int = 5, out: Path | None = None) -> dict[str, Any]:
    """Run every measurement and return (and write) the figures."""
    from dataclasses import replace

    import torch

    from dialoc_ros.model import checkpoint as ckpt
    from dialoc_ros.model.base import build_model
    from dialoc_ros.model.config import preset
    from dialoc_ros.model.text import TextEncoder

    model, config, _ = ckpt.load(checkpoint)
    text = TextEncoder.shared(config.model.text_encoder)
    figures: dict[str, Any] = {
        'machine': {'torch': torch.__version__, 'threads': torch.get_num_threads(),
                    'bf16': False, 'device': 'cpu'},
        'checkpoint': str(ckpt.resolve(checkpoint)),
        'bundled': bench_model(model, text, repeats=repeats)}
    paper = preset('paper').model
    # BERT-base is not on this machine: MiniLM stands in for the text encoder, with a
    # projection to the paper's width, so the fusion, head and ViT-B/16 are the paper's.
    paper_model = build_model(replace(paper, text_encoder='', text_dim=text.dim)).eval()
    figures['paper_architecture'] = bench_model(paper_model, text, max_turns=6, repeats=2)
    figures['node'] = bench_node(str(ckpt.resolve(checkpoint)), node_turns)
    if data is not None:
        from dialoc_ros.model.evaluate import build_eval_data, predict

        from dialoc_ros.data.way import WayDataset

        dataset = WayDataset(data)
        eval_data = build_eval_data(dataset, 'valUnseen', config, text, 'floorplan', True,
                                    limit=100, progress=False)
        started = time.perf_counter()
        predict(model, eval_data, torch.device('cpu'), progress=False)
        figures['eval_episodes_per_s'] = round(100 / (time.perf_counter() - started), 2)
    figures['peak_rss_mb'] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(json.dumps(figures, indent=1) + '\n')
    return figures


def format_bench(figures: dict[str, Any]) -> str:
    """Format the figures as tables."""
    lines = [f'torch {figures["machine"]["torch"]}, {figures["machine"]["threads"]} threads, '
             f'bf16 {figures["machine"]["bf16"]}, {figures["machine"]["device"]}']
    for name in ('bundled', 'paper_architecture'):
        f = figures[name]
        lines.append(f'{name}: map encoding median {f["map_encoding"]["median_ms"]} ms')
        lines.append(f'  {"turns":>5} {"incremental ms (p95)":>22} {"recompute ms (p95)":>20} '
                     f'{"ratio":>6}')
        for r in f['per_length']:
            lines.append(f'  {r["turns"]:>5} {r["incremental"]["median_ms"]:>12} '
                         f'({r["incremental"]["p95_ms"]:>7}) {r["recompute"]["median_ms"]:>10} '
                         f'({r["recompute"]["p95_ms"]:>7}) {r["ratio"]:>6}')
    n = figures['node']
    lines.append(f'node end to end over {n["turns"]} turns: median {n["median_ms"]} ms, '
                 f'p95 {n["p95_ms"]} ms')
    if 'eval_episodes_per_s' in figures:
        lines.append(f'evaluation: {figures["eval_episodes_per_s"]} episodes/s')
    lines.append(f'peak resident memory: {figures["peak_rss_mb"]} MB')
    return '\n'.join(lines)
