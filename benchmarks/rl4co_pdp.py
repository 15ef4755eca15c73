"""RL4CO anchor: RL4CO's attention model (Kool et al.) for pickup and delivery on the held-out sets.

RL4CO (``pip install rl4co``; the ``[rl4co]`` extra) pulls lightning, hydra and wandb, so it lives
in its own virtual environment and this script runs in three steps, two Python environments:

    .venv/bin/python benchmarks/rl4co_pdp.py export --users 5 --data out/rl4co/n5.json
    /work/venv-rl4co/bin/python benchmarks/rl4co_pdp.py train --users 5 --minutes 10 --data out/rl4co/n5.json
    .venv/bin/python benchmarks/rl4co_pdp.py score --data out/rl4co/n5.json --out results/spotnet/rl4co.json

``export`` writes the spots of the same held-out city instances that
``lavp-bench bench spotnet`` uses (coordinates only, divided by 19). ``train`` trains
RL4CO's ``AttentionModel`` (REINFORCE, greedy roll-out baseline) on **Euclidean** instances of the
same size in the unit square, with IS fixed at (0, 0) and CP at (1, 1) as on the city map, and
decodes the exported instances greedily. RL4CO's ``PDPEnv`` is a closed tour from the depot; the
subclass here makes it the open route IS -> ... -> CP (the model does not see CP: it is fixed).
The model sees coordinates only, not the map. ``score`` turns each order into the walk along the
exact shortest paths and measures it with the route check; the gap is against the exact DP.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

SCALE = 19.0  # the 20x20 city map's coordinate range


def export(users: int, out: Path) -> None:
    from lavp_bench.experiments.spotnet import heldout_sets

    (s,) = [s for s in heldout_sets(dqn=False) if s.name == f"city N={users}"]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"set": s.name, "users": users,
                               "coords": [[[c / SCALE for c in spot] for spot in i.spots] for i in s.instances]}) + "\n")
    print(f"wrote {len(s.instances)} instances to {out}")


def train(users: int, minutes: float, data: Path, seed: int) -> None:
    import torch
    from rl4co.envs import PDPEnv
    from rl4co.models import AttentionModel
    from rl4co.utils import RL4COTrainer
    from rl4co.utils.ops import gather_by_index
    from tensordict import TensorDict

    torch.set_num_threads(1)
    torch.manual_seed(seed)

    class OpenPDPEnv(PDPEnv):
        """RL4CO's PDP with IS at the origin and the route ending at CP = (1, 1), not back at the depot."""

        def _reset(self, td=None, batch_size=None):
            td = td.clone()
            td["depot"] = torch.zeros_like(td["depot"])
            return super()._reset(td, batch_size=batch_size)

        def _get_reward(self, td, actions):
            locs = td["locs"]
            ordered = gather_by_index(locs, actions)
            ends = [locs[..., :1, :], ordered, torch.ones_like(locs[..., :1, :])]
            path = torch.cat(ends, dim=-2)
            return -(path[..., 1:, :] - path[..., :-1, :]).norm(dim=-1).sum(-1)

    env = OpenPDPEnv(generator_params={"num_loc": 2 * users})
    model = AttentionModel(env, baseline="rollout", batch_size=256, train_data_size=25_600, val_data_size=1_024,
                           optimizer_kwargs={"lr": 1e-4})
    trainer = RL4COTrainer(max_time={"minutes": minutes}, max_epochs=1000, accelerator="cpu", devices=1, logger=False,
                           enable_checkpointing=False, enable_progress_bar=False)
    t0, c0 = time.perf_counter(), time.process_time()
    trainer.fit(model)
    train_s, train_cpu_s = time.perf_counter() - t0, time.process_time() - c0
    doc = json.loads(data.read_text())
    coords = torch.tensor(doc["coords"], dtype=torch.float32)  # (K, 2N+2, 2): IS, P, D, CP
    td = TensorDict({"depot": coords[:, 0], "locs": coords[:, 1:-1]}, batch_size=[len(coords)])
    policy = model.policy.eval()
    t0 = time.perf_counter()
    with torch.inference_mode():
        out = policy(env.reset(td), env, decode_type="greedy", return_actions=True)
    infer_s = time.perf_counter() - t0
    n = 2 * users + 1
    doc["rl4co"] = {"sequences": [[0, *map(int, a), n] for a in out["actions"].tolist()], "train_s": train_s,
                    "train_cpu_s": train_cpu_s,
                    "epochs": trainer.current_epoch, "infer_s_total": infer_s, "decode": "greedy, one start, all instances decoded as one batch",
                    "trained_on": f"Euclidean unit square, IS (0,0), CP (1,1), {users} users, {minutes} min"}
    data.write_text(json.dumps(doc) + "\n")
    print(f"trained {trainer.current_epoch} epochs in {train_s:.0f} s; decoded {len(coords)} instances in {infer_s:.2f} s")


def score(data: Path, out: Path) -> None:
    import statistics

    from lavp_bench.algorithms.paths import shortest_paths
    from lavp_bench.algorithms.sequencing import is_valid_sequence
    from lavp_bench.experiments.spotnet import heldout_sets
    from lavp_bench.harness import solve
    from lavp_bench.model.route import check_route

    doc = json.loads(data.read_text())
    (s,) = [s for s in heldout_sets(dqn=False) if s.name == doc["set"]]
    gaps, ok = [], 0
    for inst, seq in zip(s.instances, doc["rl4co"]["sequences"]):
        if not is_valid_sequence(seq, inst.n_users):
            continue
        check = check_route(inst, shortest_paths(inst).route_walk(seq))
        if check.valid:
            ok += 1
            opt = solve(inst, "exact").distance
            gaps.append(100 * (check.distance - opt) / opt)
    n = len(s.instances)
    row = {"set": doc["set"], "solver": "RL4CO AttentionModel (Euclidean-trained)", "instances": n, "complete": ok,
           "mean_gap_pct": statistics.fmean(gaps) if gaps else None, "max_gap_pct": max(gaps, default=None),
           "optimal_pct": 100 * sum(g <= 1e-6 for g in gaps) / n,
           "mean_ms_per_decision": 1000 * doc["rl4co"]["infer_s_total"] / n / (2 * doc["users"]),
           **{k: v for k, v in doc["rl4co"].items() if k != "sequences"}}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(row, indent=1) + "\n")
    print(row)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("step", choices=["export", "train", "score"])
    ap.add_argument("--users", type=int, default=5)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", type=Path, default=Path("out/rl4co/n5.json"))
    ap.add_argument("--out", type=Path, default=Path("results/spotnet/rl4co.json"))
    args = ap.parse_args()
    if args.step == "export":
        export(args.users, args.data)
    elif args.step == "train":
        train(args.users, args.minutes, args.data, args.seed)
    else:
        score(args.data, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
