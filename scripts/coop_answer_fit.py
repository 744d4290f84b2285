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
Fit the question chooser's answer model to a checkpoint on a selection seed.

Prints, per question kind, the mean log-probability of the observer's true answers under the
answer model for each evidence temperature (0: answer frequencies only), writes the table and
the best temperature per kind to a JSON file that ``dialoc coop --temperature FILE`` reads.

    python scripts/coop_answer_fit.py --data /work/data/synth5 --split valUnseen \
        --checkpoint default --out runs/coop/answer_fit.json
"""

import argparse
import json
from pathlib import Path

from dialoc_ros.localizer.coop import fit_answer_model


def main() -> None:
    """Run the fit and write its JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--data', required=True, help='synthetic benchmark root (selection)')
    parser.add_argument('--split', default='valUnseen')
    parser.add_argument('--checkpoint', default='default')
    parser.add_argument('--out', required=True, help='JSON file to write')
    parser.add_argument('--threads', type=int, default=0, help='torch threads (0: default)')
    args = parser.parse_args()
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    fit = fit_answer_model(args.data, args.split, args.checkpoint)
    names = list(next(iter(fit['mean_log_p_true_answer'].values())))
    print(f'{"kind":<10}' + ''.join(f'{n:>9}' for n in names) + f'{"best":>7}')
    for kind, row in fit['mean_log_p_true_answer'].items():
        print(f'{kind:<10}' + ''.join(f'{row[n]:9.3f}' for n in names)
              + f'{fit["temperature"][kind]:7.2f}')
    print(f'mean over kinds: {fit["mean_over_kinds"]}; default {fit["temperature"]["default"]}')
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(fit, indent=1) + '\n', encoding='utf-8')
    print(f'wrote {args.out}')


if __name__ == '__main__':
    main()
