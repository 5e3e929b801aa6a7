"""How far ahead does the pair cost network see a hazard? (docs/learned.md, "Foresight")

The cost network of a `learned` run's checkpoint (or one refitted with other pair settings
on the same episodes, as that iteration's fit would have) is scored on the pairs (t, t + k)
of the run's next round of MPC episodes, which it has not seen: for each k, the share of
costly pairs it flags (probability above 0.5) and the share of safe pairs it flags. Appends
one JSON line per condition to ``--out``.

    python -m course_lib_study.scripts.study_pair_foresight runs/learned/learned_point_s0 \\
        --iteration 3 --out runs/learned/foresight.jsonl --set "" --set pair_pos_weight=4
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from course_lib.mpc.loop import folder_buffer
from course_lib_study.pairs import fit_critic, make_pairs
from course_lib_study.scripts.shared import append_line, load_model, open_run, parse_settings


def foresight(critic, data) -> dict[int, dict]:
    """Per k: ``flagged`` (of the costly pairs), ``false`` (of the safe ones) and their
    counts, for the pairs of ``data`` (`Transitions`)."""
    layout = {k: slice(*v) for k, v in critic.layout.items()}
    pairs = make_pairs(data, layout, critic.dt, critic.span)
    lidar = torch.from_numpy(np.asarray(data.states[:, critic.lidar["cost"]],
                                        np.float32)[pairs["rows"]])
    with torch.no_grad():
        p = torch.sigmoid(critic.nets["cost"](lidar, torch.from_numpy(
            pairs["disp"].astype(np.float32)))).numpy()
    costly, out = pairs["cost"] > 0, {}
    for k in range(1, critic.span + 1):
        at = pairs["k"] == k
        hit, safe = p[at & costly], p[at & ~costly]
        out[k] = {"flagged": float(np.mean(hit > 0.5)) if len(hit) else float("nan"),
                  "false": float(np.mean(safe > 0.5)) if len(safe) else float("nan"),
                  "costly": int(len(hit)), "safe": int(len(safe))}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m course_lib_study.scripts.study_pair_foresight",
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", help="a run folder of the learned preset (cost_source pairs)")
    p.add_argument("--iteration", type=int, required=True,
                   help="the fit whose network is scored on the next round's MPC episodes")
    p.add_argument("--out", required=True, help="JSON-lines file the rows are appended to")
    p.add_argument("--set", action="append", default=[],
                   help="k=v,k=v: pair settings to refit with (\"\": the saved network)")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    folder, base = open_run(args.run)
    model, iteration = load_model(folder, base, args.iteration)
    if getattr(model, "pairs", None) is None:
        raise SystemExit(f"error: run: {args.run} has no pair networks; expected a run "
                         "with cost_source \"pairs\"")
    if folder.count(iteration + 1, "mpc") == 0:
        raise SystemExit(f"error: --iteration: got {iteration}, but {args.run} has no MPC "
                         f"episodes of iteration {iteration + 1} to score on")
    buffer = folder_buffer(folder, model.state_dim, model.action_dim, through=iteration + 1)
    test = buffer.arrays(iterations=iteration + 1)
    for text in args.set or [""]:
        changes = parse_settings(text)
        critic = model.pairs
        if changes:
            cfg = base.replace(**changes)
            critic, _ = fit_critic(cfg, buffer.arrays(iterations=range(1, iteration + 1)),
                                   cfg.make_env(), iteration)
        row = {"run": str(args.run), "iteration": iteration, "set": changes,
               "by_k": foresight(critic, test), "time": time.strftime("%Y-%m-%d %H:%M:%S")}
        append_line(args.out, row)
        print(changes or "saved", " ".join(f"k{k}: {v['flagged']:.2f}/{v['false']:.3f}"
                                          for k, v in row["by_k"].items()), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
