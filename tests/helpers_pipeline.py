"""The shipped specimen through the pipeline, for the tests of what comes after planning."""

from functools import lru_cache


@lru_cache(maxsize=None)
def left_right(model, condition: str = "realistic", seed: int = 0, step_mm: float = 10.0, cell=None):
    """(scene, joint, perceived, plan) of the left-right as-built of ``model``'s joint, scanned every
    ``step_mm`` with the Gocator 2350 in ``condition``; ``cell`` sets the planner's limits."""
    from bimadapt.model import load_model
    from bimadapt.pipeline import perceive, plan
    from bimadapt.sense.plan import PlanOptions
    from bimadapt.sense.scenario import simulate_joint

    scene = load_model(model)
    joint = next(iter(scene.joints.values()))
    run = simulate_joint(scene, joint, "left-right", "gocator2350", condition=condition, seed=seed,
                         plan_options=PlanOptions(step_mm=step_mm))
    pj = perceive(scene, joint, run.sim.scan)
    return scene, joint, pj, plan(pj, joint, cell=cell)
