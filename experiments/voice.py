"""Voice to action: say (or give a WAV / FLAC of) a command, watch the agent do it.

    python -m experiments.voice --say "go to the kitchen and then find the red chair" [--robot]
    python -m experiments.voice --wav cmd1.wav stop.wav --interrupt      # the second arrives while it moves
    python -m experiments.voice --text "find the sofa in the living room" --agent tier3 --episode 4

Options: ``--dataset`` (default small) and ``--house`` / ``--start`` / ``--heading`` (default: the first
val_unseen house, its first viewpoint) or ``--episode K`` (val_unseen instruction row K: its house, start, heading;
and its goal, for SR / SPL); ``--agent tier1 | tier3 | CHECKPOINT`` (tier 1 modular with the ground-truth detector;
tier 3 zero-shot on the symbolic encoder, or ``--clip RUN`` for the CLIP-style one; a training workdir for a learned
panoramic agent); ``--robot`` (the MJX robot by waypoints, with the safety monitor: ``--threshold`` metres,
``--lookahead`` seconds); ``--steps`` / ``--seconds`` per sub-task; ``--asr pocketsphinx | URL`` (an
OpenAI-compatible ``/v1/audio/transcriptions`` server); ``--lm lm | jsgf | general``; ``--planner-url URL`` (an
OpenAI-compatible chat-completions server for the intents; default the tier-1-parser rules); ``--voice`` /
``--speed`` for ``--say`` (espeak-ng). Several commands run one after another; with ``--interrupt`` each later one
is put on the command queue when the previous plan's first sub-task ends (mid-plan: a "stop" cancels the rest).

Writes to ``--out`` (default runs/voice): ``transcript.json``, ``plan.json``, ``trajectory.json``, ``metrics.json``,
``feedback.txt`` (one line per event, as printed) and ``map.png`` (top-down map: the path on the graph, the robot's
driven track).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from vlnjax import cli, fileio
from vlnjax.env import metrics as GM
from vlnjax.env.world import types
from vlnjax.report import maps as maps_lib
from vlnjax.voice import asr as ASR
from vlnjax.voice import executor as EX
from vlnjax.voice import frontend as F
from vlnjax.voice import intent as I
from vlnjax.voice import monitor as Mon


def parse_args(argv):
    p = cli.ArgumentParser(prog="python -m experiments.voice", description=__doc__.split("\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--wav", nargs="+", type=cli.nonempty,
                     help="WAV / FLAC files (16-bit PCM, any rate), one command each")
    src.add_argument("--say", nargs="+", help="command texts to synthesise with espeak-ng")
    src.add_argument("--text", nargs="+", help="command texts, no speech (the planner and executor only)")
    p.add_argument("--dataset", default="small")
    p.add_argument("--house", type=int, default=None)
    p.add_argument("--start", type=int, default=0)
    p.add_argument("--heading", type=float, default=0.0)
    p.add_argument("--episode", type=int, default=None, help="a val_unseen instruction row (house, start, goal)")
    p.add_argument("--agent", default="tier1", help="tier1 | tier3 | a training workdir / checkpoint")
    p.add_argument("--clip", default="", help="tier 3: an experiments.pretrain_clip run (default: symbolic)")
    p.add_argument("--robot", action="store_true", help="execute on the MJX robot by waypoints")
    p.add_argument("--threshold", type=cli.number(lo=0.0), default=Mon.MonitorConfig.threshold)
    p.add_argument("--lookahead", type=cli.number(lo=0.0), default=Mon.MonitorConfig.lookahead_s)
    p.add_argument("--steps", type=cli.number(lo=1, integer=True), default=Mon.Budget.steps)
    p.add_argument("--seconds", type=cli.number(lo=0.0, lo_open=True), default=Mon.Budget.seconds)
    p.add_argument("--asr", default="pocketsphinx", help="pocketsphinx | URL of a /v1/audio/transcriptions server")
    p.add_argument("--lm", default="lm", choices=("lm", "jsgf", "general"))
    p.add_argument("--planner-url", default="", help="OpenAI-compatible chat-completions URL for the intents")
    p.add_argument("--min-confidence", type=cli.number(lo=0.0, hi=1.0), default=I.MIN_CONFIDENCE)
    p.add_argument("--voice", default="en-us")
    p.add_argument("--speed", type=cli.number(lo=80, hi=450), default=150)
    p.add_argument("--interrupt", action="store_true", help="later commands arrive while the previous one moves")
    p.add_argument("--out", default="runs/voice")
    return p.parse_args(argv)


def build_world(args):
    """(agent, houses, nd, house, start, heading, episode or None)."""
    from vlnjax.voice import agents as AG

    if args.agent in ("tier1", "tier3"):
        from vlnjax.train import data as data_lib

        nd = data_lib.from_synthetic(args.dataset, features="none")
        houses = nd.houses
        agent = AG.tier1(houses, args.dataset, progress=True) if args.agent == "tier1" else \
            AG.tier3(houses, args.dataset, args.clip, progress=True)
    else:
        agent, nd = AG.learned(args.agent)
        houses = nd.houses
    sp = nd.split("val_unseen")
    ep = None
    if args.episode is not None:
        if not 0 <= args.episode < sp.size:
            raise ValueError(f"--episode {args.episode}: val_unseen has rows 0..{sp.size - 1}")
        ep = types.take(types.to_numpy(sp.episodes), np.asarray([args.episode]))
        return agent, houses, nd, int(ep.house[0]), int(ep.start[0]), float(ep.heading[0]), ep
    house = int(sp.episodes.house[0]) if args.house is None else args.house
    if not 0 <= house < houses.vp_mask.shape[0]:
        raise ValueError(f"--house {house}: the dataset has houses 0..{houses.vp_mask.shape[0] - 1}")
    if not (0 <= args.start < houses.vp_mask.shape[1] and bool(houses.vp_mask[house, args.start])):
        raise ValueError(f"--start {args.start}: not a viewpoint of house {house} "
                         f"({int(houses.vp_mask[house].sum())} viewpoints)")
    return agent, houses, nd, house, args.start, args.heading, None


def main_(argv) -> int:
    args = parse_args(argv)
    out = fileio.make_dirs(Path(args.out))
    if args.say and not F.have_espeak():
        raise ValueError("--say needs espeak-ng (apt-get install espeak-ng); give --wav FILE or --text instead")
    if args.wav:  # bad audio fails before the slow set-up
        from vlnjax.voice import audio as A

        for w in args.wav:
            A.read_audio(w)
    asr = None
    if args.wav or args.say:
        asr = ASR.OpenAITranscriptionASR(args.asr) if args.asr.startswith(("http://", "https://")) else \
            F.default_asr(args.dataset, args.lm)
    rules = F.RulePlanner(args.min_confidence)
    planner = F.ChatIntentPlanner(args.planner_url, fallback=rules) if args.planner_url else rules
    fe = F.FrontEnd(asr, planner)
    agent, houses, nd, house, node, heading, ep = build_world(args)
    robot = None
    if args.robot:
        from vlnjax.voice import robot as R

        robot = R.RobotDriver(agent.world, observe=getattr(agent.env, "observe", ()),
                              monitor=Mon.MonitorConfig(threshold=args.threshold, lookahead_s=args.lookahead))
    lines: list[str] = []

    def say(e):
        print(e.line(), flush=True)
        lines.append(e.line())

    # commands: (name, heard) -- transcription happens when the command is taken
    sources = [("wav", w) for w in args.wav or []] + [("say", t) for t in args.say or []] + \
              [("text", t) for t in args.text or []]

    def hear(kind, src):
        if kind == "wav":
            return fe.hear_file(src)
        if kind == "say":
            return fe.hear(*F.espeak(src, args.voice, int(args.speed)))
        return fe.read(src)

    queue = EX.CommandQueue(fe)
    transcripts, plans, runs = [], [], []
    pending = list(sources)
    rstate = None
    print(f"agent: {agent.name}; {'MJX robot by waypoints, monitor ' + str(robot.monitor) if robot else 'graph'}; "
          f"house {house}, start viewpoint {node} ({EX.room_name(houses, house, node)})", flush=True)
    ex = EX.Executor(agent, houses, robot=robot, budget=Mon.Budget(int(args.steps), args.seconds), feedback=say)
    while pending:
        kind, src = pending.pop(0)
        heard = hear(kind, src)
        plan = heard.plan
        transcripts.append({"source": f"{kind}:{src}", "transcript": plan.transcript, "confidence": plan.confidence,
                            "asr_s": heard.asr_s, "plan_s": heard.plan_s})
        print(f'heard: "{plan.transcript}"' + (f" (confidence {plan.confidence:.2f})" if plan.confidence is not None
                                               else ""), flush=True)
        plans.append(plan.to_json())
        if args.interrupt and pending:  # the next command is spoken while this plan moves
            nk, ns = pending.pop(0)
            nxt = hear(nk, ns)
            transcripts.append({"source": f"{nk}:{ns}", "transcript": nxt.plan.transcript,
                                "confidence": nxt.plan.confidence, "asr_s": nxt.asr_s, "plan_s": nxt.plan_s})
            delivered = []

            def hook(e, nxt=nxt):
                say(e)
                if e.kind in ("arrived", "gave_up") and not delivered:  # after the first sub-task: mid-plan
                    delivered.append(1)
                    queue.put(nxt.plan)

            ex.feedback = hook
        else:
            ex.feedback = say
        res = ex.run(plan, house, node, heading, queue=queue, robot_state=rstate)
        rstate = getattr(ex, "robot_state", None)
        runs.append(res)
        if res.subtasks:
            node = res.subtasks[-1].nodes[-1]
        for later in queue.later:  # commands received mid-plan run next
            pending.insert(0, ("text", later.transcript))
        queue.later.clear()
    write_outputs(out, args, agent, houses, house, transcripts, plans, runs, ep, robot, lines)
    return 0


def write_outputs(out, args, agent, houses, house, transcripts, plans, runs, ep, robot, lines):
    nodes = []
    poses = []
    for r in runs:
        for s in r.subtasks:
            nodes.extend(s.nodes if not nodes else s.nodes[1:])
            poses.extend(s.poses)
    pos = np.asarray(houses.vp_pos[house])[nodes, :2] if nodes else np.zeros((0, 2))
    length = float(np.linalg.norm(np.diff(pos, axis=0), axis=-1).sum()) if len(pos) > 1 else 0.0
    metrics = {"agent": agent.name, "execution": "robot" if robot else "graph", "house": house,
               "commands": len(transcripts), "decisions": sum(s.steps for r in runs for s in r.subtasks),
               "path_length_m": length, "seconds": sum(r.seconds for r in runs),
               "subtasks": [{"task": s.subtask.describe(), "outcome": s.outcome, "reached": s.reached,
                             "steps": s.steps, "seconds": s.seconds} for r in runs for s in r.subtasks],
               "aborted": [r.aborted for r in runs],
               "final_room": EX.room_name(houses, house, nodes[-1]) if nodes else None}
    if robot is not None and poses:
        xy = np.asarray([p[:2] for p in poses])
        metrics["driven_m"] = float(np.linalg.norm(np.diff(xy, axis=0), axis=-1).sum())
    if ep is not None and nodes:
        import jax.numpy as jnp

        traj = jnp.asarray(np.asarray(nodes, np.int32)[None])
        m = GM.summarize(GM.batch_metrics(houses, ep, traj, jnp.asarray([len(nodes)])))
        metrics["episode"] = {k: m[k] for k in ("NE", "SR", "SPL", "nDTW", "TL")}
    fileio.write_json(out / "transcript.json", transcripts, "transcripts", indent=1)
    fileio.write_json(out / "plan.json", plans, "plans", indent=1)
    fileio.write_json(out / "trajectory.json", {"house": house, "nodes": [int(n) for n in nodes],
                                                "poses": [[float(v) for v in p] for p in poses],
                                                "runs": [r.to_json() for r in runs]}, "trajectory", indent=1)
    fileio.write_json(out / "metrics.json", metrics, "metrics", indent=1)
    fileio.write_text(out / "feedback.txt", "\n".join(lines) + "\n", "feedback lines")
    path = [(np.asarray(nodes), "tab:red", "voice agent")] if nodes else []
    if ep is not None:
        path.insert(0, (np.asarray(ep.path[0])[: int(ep.path_len[0])], "tab:green", "reference"))
    tracks = [(np.asarray([p[:2] for p in poses]), "tab:blue", "robot (MJX)")] if robot is not None and poses else None
    title = " / ".join(t["transcript"] for t in transcripts)[:90]
    fig = maps_lib.top_down_map(houses.index(house), path=path, tracks=tracks, title=f'"{title}"')
    fileio.save_figure(fig, out / "map.png", "map", dpi=90)
    print(f"wrote {out}/: transcript.json plan.json trajectory.json metrics.json feedback.txt map.png")


def main(argv=None) -> int:
    return cli.run_main(main_, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    raise SystemExit(main())
