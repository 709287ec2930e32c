"""The figures the README quotes: the built-in example's plan and its spread of starts, and
the wall-and-post example's two-contact plan.

python benchmarks/figures.py   # plan_example.png, plan_contact_vs_free.png, wall_and_post.png
python benchmarks/figures.py wall_and_post   # only wall_and_post.png
"""

import sys
from pathlib import Path

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import smoothcurve as sc  # noqa: E402
from smoothcurve.io.config import example_path  # noqa: E402
from smoothcurve.plotting import plot_comparison, plot_plan, plot_starts  # noqa: E402

OUT = Path(__file__).parent / "results"


def wall_and_post():
    problem, settings = sc.load_problem(example_path("wall_and_post"))
    result = sc.plan(
        problem, jax.random.key(settings["seed"]), settings["starts"], model=settings["model"]
    )
    print(result.summary())
    fig, ax = plt.subplots(figsize=(5.5, 5))
    plot_plan(result, ax, title="leaning on a wall and a post at once (2 contacts)")
    ax.set_xlim(-0.2, 1.2)
    ax.set_ylim(-0.3, 1.0)
    fig.tight_layout()
    OUT.mkdir(exist_ok=True)
    fig.savefig(OUT / "wall_and_post.png", dpi=110)
    print(f"wrote {OUT / 'wall_and_post.png'}")


def main():
    if sys.argv[1:] == ["wall_and_post"]:
        return wall_and_post()
    problem, settings = sc.load_problem(example_path())
    result = sc.plan(
        problem, jax.random.key(settings["seed"]), settings["starts"], model=settings["model"]
    )
    print(result.summary())
    fig, axes = plt.subplots(1, 2, figsize=(10, 5))
    plot_plan(result, axes[0])
    plot_starts(result, axes[1])
    fig.tight_layout()
    OUT.mkdir(exist_ok=True)
    fig.savefig(OUT / "plan_example.png", dpi=110)
    free = sc.plan(problem, jax.random.key(settings["seed"]), settings["starts"], contact=False)
    print(free.summary())
    plot_comparison(free, result).savefig(OUT / "plan_contact_vs_free.png", dpi=110)
    print(f"wrote {OUT / 'plan_example.png'} and {OUT / 'plan_contact_vs_free.png'}")
    wall_and_post()


if __name__ == "__main__":
    main()
