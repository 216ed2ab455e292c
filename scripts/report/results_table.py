"""Tables 2 and 3: our test-case metrics beside the paper's (python scripts/report/results_table.py).

Reads results/orca_SCENARIO.json and policy/checkpoints/NAME_SCENARIO.eval.json, each written
by `st2orl evaluate --policy NAME --scenario SCENARIO --episodes 500 --json ...`; for the value
methods (CADRL, LSTM-RL, SARL) also NAME_SCENARIO.cv.eval.json, the deployable lookahead; for
DS-RNN also dsrnn_2m_SCENARIO.eval.json where a 2 M-step continuation was run.
"""

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAPER = {  # Success, Collision, Time (s), Reward, Efficiency (Tables 2-3)
    "simple": {
        "orca": (93.4, 6.6, 14.0, 0.785, None),
        "bc": (85.6, 14.4, 14.0, 0.707, 0.141),
        "iql": (89.4, 10.6, 12.2, 0.786, 0.157),
        "st2orl": (98.4, 1.6, 12.5, 0.960, 0.192),
        "cadrl": (95.2, 4.2, 17.2, 0.560, 0.067),
        "lstm_rl": (96.6, 3.8, 13.2, 0.788, 0.107),
        "sarl": (99.4, 0.6, 11.4, 1.025, 0.147),
        "dsrnn": (95.6, 4.4, 12.0, 0.905, 0.090),
    },
    "complex": {
        "orca": (92.8, 7.2, 16.2, 0.656, None),
        "bc": (80.2, 19.8, 18.2, 0.464, 0.093),
        "iql": (86.0, 14.0, 13.4, 0.657, 0.131),
        "st2orl": (97.6, 2.4, 13.5, 0.873, 0.175),
        "cadrl": (83.0, 12.2, 25.0, 0.156, 0.018),
        "lstm_rl": (96.2, 3.4, 15.0, 0.667, 0.092),
        "sarl": (98.4, 1.6, 11.8, 0.971, 0.136),
        "dsrnn": (93.4, 6.6, 14.0, 0.721, 0.072),
    },
}
LABEL = {
    "orca": "ORCA",
    "bc": "BC",
    "iql": "IQL",
    "st2orl": "ST2-ORL",
    "cadrl": "CADRL",
    "lstm_rl": "LSTM-RL",
    "sarl": "SARL",
    "dsrnn": "DS-RNN",
}
VALUE_METHODS = ("cadrl", "lstm_rl", "sarl")
LONGER = {"dsrnn": ("dsrnn_2m", "DS-RNN (2 M steps)")}  # a second row where the 1 M curve still rose


def ours(name, scenario, kind="eval"):
    path = (
        ROOT / "results" / f"orca_{scenario}.json"
        if name == "orca"
        else ROOT / "policy/checkpoints" / f"{name}_{scenario}.{kind}.json"
    )
    return json.loads(path.read_text()) if path.exists() else None


def cell(v, fmt):
    return "–" if v is None else fmt.format(v)


def table(scenario):
    lines = [
        f"| {scenario} | Success | Collision | Time | Reward | Efficiency "
        "| paper: Success / Collision / Time / Reward / Efficiency |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, p in PAPER[scenario].items():
        m = ours(name, scenario)
        paper = f"{p[0]:.1f}% / {p[1]:.1f}% / {p[2]:.1f} s / {p[3]:.3f} / {cell(p[4], '{:.3f}')}"
        if m is None:
            lines.append(f"| {LABEL[name]} | not trained | | | | | {paper} |")
            continue
        rows = [(LABEL[name] + (" (query_env)" if name in VALUE_METHODS else ""), m, paper)]
        cv = ours(name, scenario, "cv.eval") if name in VALUE_METHODS else None
        if cv:
            rows.append((f"{LABEL[name]} (cv)", cv, ""))
        longer = ours(LONGER[name][0], scenario) if name in LONGER else None
        if longer:
            rows.append((LONGER[name][1], longer, ""))
        for label, r, p_cell in rows:
            lines.append(
                f"| {label} | {r['success_rate']:.1%} | {r['collision_rate']:.1%} | "
                f"{cell(r['nav_time_s'], '{:.1f} s')} | {r['reward_crowdnav_g0.99']:.3f} | "
                f"{cell(r['efficiency'], '{:.3f}')} | {p_cell} |"
            )
    return "\n".join(lines)


if __name__ == "__main__":
    for s in PAPER:
        print(table(s) + "\n")
