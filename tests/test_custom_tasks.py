"""Users' own Gymnasium environments: from the command line (a module in the current
directory), from a TOML file and from Python (a callable), with the user's names."""

from __future__ import annotations

import inspect
import json
import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import basil_gp as bg
from basil_gp import export
from basil_gp.app.cli import main
from basil_gp.base import tasks
from basil_gp.search.evaluator import test_seeds

VARIABLES = "position,velocity"
ACTIONS = "left,stay,right"
NAMED = "if position < -0.1 then right\nelif position > 0.1 then left\nelse stay\n"


class MyCar(gym.Env):
    """A car on a line, to be kept near 0; episodes end past |x| = 1."""

    def __init__(self, reward_scale: float = 1.0, push: float = 0.02):
        self.observation_space = gym.spaces.Box(
            np.array([-1.5, -0.5]), np.array([1.5, 0.5]), dtype=np.float64
        )
        self.action_space = gym.spaces.Discrete(3)
        self.reward_scale, self.push = reward_scale, push

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = float(self.np_random.uniform(-0.5, 0.5))
        self.v = float(self.np_random.uniform(-0.05, 0.05))
        return np.array([self.x, self.v]), {}

    def step(self, action):
        noise = float(self.np_random.normal(0.0, 0.005))
        self.v = 0.9 * self.v + self.push * (int(action) - 1) + noise
        self.x += self.v
        reward = self.reward_scale * (1.0 - abs(self.x))
        return np.array([self.x, self.v]), reward, abs(self.x) > 1.0, False, {}


class OddSpaces(gym.Env):
    """An env with one of the spaces basil-gp does not support."""

    SPACES = {
        "discrete_obs": (gym.spaces.Discrete(4), gym.spaces.Discrete(2)),
        "image_obs": (gym.spaces.Box(0, 255, (8, 8), np.uint8), gym.spaces.Discrete(2)),
        "box_action": (gym.spaces.Box(-1.0, 1.0, (2,)), gym.spaces.Box(-1.0, 1.0, (1,))),
        "actions_from_1": (gym.spaces.Box(-1.0, 1.0, (2,)), gym.spaces.Discrete(3, start=1)),
    }

    def __init__(self, kind: str = "discrete_obs"):
        self.observation_space, self.action_space = self.SPACES[kind]

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, True, False, {}


MODULE = "\n\n".join([
    "import gymnasium as gym\nimport numpy as np",
    inspect.getsource(MyCar),
    inspect.getsource(OddSpaces),
    'gym.register("MyCar-v0", entry_point=MyCar, max_episode_steps=50)\n'
    'gym.register("OddSpaces-v0", entry_point=OddSpaces, max_episode_steps=10)\n',
])


@pytest.fixture(scope="module")
def user_dir(tmp_path_factory) -> Path:
    """A directory as a user has it: ``my_envs.py`` registering the envs, a policy."""
    path = tmp_path_factory.mktemp("user")
    (path / "my_envs.py").write_text(MODULE, encoding="utf-8")
    (path / "named.basil").write_text(NAMED, encoding="utf-8")
    return path


@pytest.fixture
def in_user_dir(user_dir, monkeypatch) -> Path:
    """The current directory is ``user_dir`` and ``my_envs`` imports from it."""
    monkeypatch.chdir(user_dir)
    monkeypatch.syspath_prepend(str(user_dir))
    return user_dir


def basil(args: list[str], cwd: Path, how: str = "module") -> subprocess.CompletedProcess:
    """``basil ARGS`` in ``cwd``, as ``python -m basil_gp.app.cli`` or the console script."""
    if how == "module":
        command = [sys.executable, "-m", "basil_gp.app.cli", *args]
    else:
        command = [str(Path(sys.executable).parent / "basil"), *args]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # only cwd finds my_envs
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


SMALL = ["--population", "10", "--generations", "2", "--validation-episodes", "10",
         "--test-episodes", "10", "--quiet"]


def printed_policy(stdout: str) -> str:
    """The policy block of ``basil evolve``'s summary."""
    match = re.search(r"best policy \(.*\):\n\n(.*?)\n\n", stdout, re.S)
    assert match, stdout
    return match.group(1)


def assert_speaks_names(policy_text: str) -> None:
    """Every variable and action in ``policy_text`` is one of the user's names."""
    assert "s[" not in policy_text
    actions = re.findall(r"(?:then|else) (\w+)", policy_text)
    assert actions and set(actions) <= set(ACTIONS.split(",")), policy_text
    variables = re.findall(r"(\w+) [<>] ", policy_text)
    assert set(variables) <= set(VARIABLES.split(",")), policy_text


# -- the command line: basil evolve ----------------------------------------------------


@pytest.mark.parametrize("how", ["module", "script"])
def test_evolve_a_users_env_as_a_user_runs_it(user_dir, tmp_path, how):
    if how == "script" and not (Path(sys.executable).parent / "basil").exists():
        pytest.skip("the basil console script is not installed next to this interpreter")
    out = tmp_path / "run"
    done = basil(["evolve", "my_envs:MyCar-v0", "--variables", VARIABLES, "--actions",
                  ACTIONS, "--out", str(out), *SMALL], cwd=user_dir, how=how)
    assert done.returncode == 0, done.stderr
    assert (out / "best.basil").is_file()
    assert_speaks_names(printed_policy(done.stdout))
    config = json.loads((out / "config.json").read_text())
    assert config["env"] == "my_envs:MyCar-v0"
    # the report lists the settings as resolved: the λ derived from the return scale
    report = (out / "report.md").read_text()
    assert f"| `lam` | `{tasks.derived_lam(make_car)}` |" in report
    assert "| `validation_episodes` | `10` |" in report
    assert config["variables"] == VARIABLES.split(",")
    assert config["actions"] == ACTIONS.split(",")


def test_evolve_from_a_toml_config(user_dir, tmp_path, monkeypatch):
    config = tmp_path / "car.toml"
    config.write_text(
        'env = "my_envs:MyCar-v0"\n'
        'variables = ["position", "velocity"]\n'
        'actions = ["left", "stay", "right"]\n'
        "population = 10\ngenerations = 2\nvalidation_episodes = 10\ntest_episodes = 10\n"
        "[env_kwargs]\nreward_scale = 2.0\n",
        encoding="utf-8",
    )
    out = tmp_path / "run"
    done = basil(["evolve", "--config", str(config), "--out", str(out), "--quiet"],
                 cwd=user_dir)
    assert done.returncode == 0, done.stderr
    assert_speaks_names(printed_policy(done.stdout))
    assert json.loads((out / "config.json").read_text())["env_kwargs"] == {"reward_scale": 2.0}
    # the reported test return is the one with reward_scale = 2, not the default env's
    monkeypatch.syspath_prepend(str(user_dir))
    best = bg.parse((out / "best.basil").read_text())
    doubled = bg.get_task("my_envs:MyCar-v0", env_kwargs={"reward_scale": 2.0})
    mean = bg.evaluate(best, doubled, seeds=test_seeds(10))[0].mean()
    assert f"test return   {mean:.2f}" in done.stdout
    assert bg.evaluate(best, "my_envs:MyCar-v0", seeds=test_seeds(10))[0].mean() == mean / 2


# -- the command line: the other commands, in this process ----------------------------

TASK = ["--env", "my_envs:MyCar-v0", "--variables", VARIABLES, "--actions", ACTIONS]


def test_eval_reads_names_and_env_kwargs_change_the_env(in_user_dir, capsys):
    def mean(*extra: str) -> float:
        assert main(["eval", "named.basil", *TASK, "--episodes", "20", "--json", *extra]) == 0
        return json.loads(capsys.readouterr().out)["mean"]

    plain = mean()
    assert plain == bg.evaluate(
        bg.parse(NAMED, task=bg.get_task("my_envs:MyCar-v0", obs_names=VARIABLES.split(","),
                                         action_names=ACTIONS.split(","))),
        "my_envs:MyCar-v0", seeds=test_seeds(20),
    )[0].mean()
    assert mean("--env-kwargs", '{"reward_scale": 2.0}') == 2 * plain  # rewards doubled
    assert mean("--env-kwargs", '{"push": 0.0}') != plain  # the actions do nothing


def test_explain_export_verify_and_usage_speak_the_users_names(in_user_dir, capsys):
    assert main(["explain", "named.basil", *TASK, "--steps", "3"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("step 0: position=") and "velocity=" in lines[0]
    assert all(re.search(r"-> (left|stay|right)  reward", line) for line in lines[:3])

    assert main(["export", "named.basil", *TASK, "--format", "markdown"]) == 0
    assert capsys.readouterr().out.splitlines() == [
        "1. If `position < -0.1`, then **right**.",
        "2. If `position > 0.1`, then **left**.",
        "3. Otherwise, **stay**.",
    ]
    assert main(["export", "named.basil", *TASK, "--format", "python"]) == 0
    code = capsys.readouterr().out
    assert "return 2  # right" in code and "return 1  # stay" in code

    assert main(["verify", "named.basil", *TASK]) == 0
    assert "task my_envs:MyCar-v0: ok" in capsys.readouterr().out

    assert main(["eval", "named.basil", *TASK, "--episodes", "5", "--usage"]) == 0
    assert "rule 1" in (out := capsys.readouterr().out) and "position < -0.1 -> right" in out

    assert main(["simplify", "named.basil", *TASK, "--names"]) == 0
    assert capsys.readouterr().out == NAMED


BAD = [
    (["eval", "named.basil", *TASK, "--env-kwargs", "{bad"], "not valid JSON"),
    (["eval", "named.basil", *TASK, "--env-kwargs", "[1, 2]"], "must be a JSON object"),
    (["eval", "named.basil", *TASK, "--env-kwargs", '{"speed": 1}'],
     "unexpected keyword argument 'speed'"),
    (["explain", "named.basil", "--env", "my_envs:MyCar-v0", "--variables", "x,y,z"],
     "has 2 state variables, but 3 names were given"),
    (["export", "named.basil", "--env", "my_envs:MyCar-v0", "--actions", "a,b"],
     "has 3 actions, but 2 names were given"),
    (["verify", "named.basil", "--env", "my_envs:MyCar-v0", "--variables", "if,v"],
     "'if' cannot name a state variable"),
    (["eval", "named.basil", "--env", "my_envs:MyCar-v0", "--variables", "s,v"],
     "'s' cannot name a state variable"),
    (["eval", "named.basil", "--env", "my_envs:MyCar-v0", "--actions", "go,go,stop"],
     "action names must differ; go appears twice"),
    (["eval", "named.basil", "--env", "no_such_module:MyCar-v0"],
     "cannot import module 'no_such_module'"),
    (["eval", "named.basil", "--env", "my_envs:MyCr-v0"],
     "module 'my_envs' does not register 'MyCr-v0'; did you mean 'my_envs:MyCar-v0'?"),
    (["eval", "named.basil", "--env", "json:Nothing-v0"], "'Nothing-v0' is not registered"),
    (["eval", "named.basil", "--env", "MyBike-v0"], "give the module that registers it"),
    (["export", "named.basil", "--variables", VARIABLES], "--variables shape a task"),
    (["render", "named.basil", *TASK, "--steps", "2", "--out", "x.gif"],
     "cannot be drawn: its env takes no render_mode argument"),
]


@pytest.mark.parametrize("args, message", BAD, ids=[" ".join(a[2:]) for a, _ in BAD])
def test_bad_task_flags_are_one_message_and_status_2(in_user_dir, capsys, recwarn, args,
                                                     message):
    assert main(args) == 2
    assert not recwarn.list, [str(w.message) for w in recwarn]  # no warning beside it
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"basil {args[0]}: error: "), captured.err
    assert message in lines[0]
    assert captured.out == ""


def test_an_env_made_with_an_unlisted_render_mode_keeps_its_warning():
    spec = bg.get_task("CartPole-v1")  # its env takes any render_mode, listed or not
    with pytest.warns(UserWarning, match="render_mode"):
        spec.make_env(render_mode="unlisted").close()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(UserWarning, match="render_mode"):
            spec.make_env(render_mode="unlisted")


def test_names_without_the_flags_say_how_to_give_them(in_user_dir, capsys):
    assert main(["eval", "named.basil", "--env", "my_envs:MyCar-v0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("basil eval: error: line 1, column 4: unknown variable name 'position'")
    assert "--variables a,b,..." in err and "Traceback" not in err


@pytest.mark.parametrize("kind", sorted(OddSpaces.SPACES))
def test_unsupported_spaces_say_what_is_supported(in_user_dir, capsys, kind):
    supported = "supports a flat (1-D) Box observation space and a Discrete action space"
    with pytest.raises(bg.TaskError, match=re.escape(supported)):
        bg.get_task(lambda: OddSpaces(kind))
    args = ["eval", "named.basil", "--env", "my_envs:OddSpaces-v0", "--env-kwargs",
            json.dumps({"kind": kind})]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("basil eval: error: ") and supported in err and err.count("\n") == 1


def test_unsupported_spaces_name_the_problem_and_a_way_out():
    def message(kind: str) -> str:
        with pytest.raises(bg.TaskError) as info:
            bg.get_task(lambda: OddSpaces(kind))
        return str(info.value)

    assert "Discrete(4) observation space" in message("discrete_obs")
    assert "FlattenObservation" in message("image_obs")
    assert "action space" in message("box_action") and "ActionWrapper" in message("box_action")
    assert "numbers its actions from 1" in message("actions_from_1")


# -- Python --------------------------------------------------------------------------


def make_car() -> gym.Env:
    return gym.wrappers.TimeLimit(MyCar(), max_episode_steps=50)


def bare_car() -> gym.Env:
    return MyCar()  # no time limit


POLICY = bg.parse("if s[0] < -0.1 then 2 elif s[0] > 0.1 and s[1] > -0.02 then 0 else 1")


def plain_loop(policy, make_env, seed: int) -> float:
    env = make_env()
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(policy.act(obs))
        total += float(reward)
        done = terminated or truncated
    return total


def test_a_callable_task_is_specced_from_its_env():
    spec = bg.get_task(make_car)
    assert (spec.id, spec.obs_dim, spec.n_actions, spec.max_episode_steps) == (
        "make_car", 2, 3, 50)
    assert spec.obs_low == (-1.5, -0.5) and spec.obs_names is None
    assert bg.get_task(make_car, name="car").id == "car"
    assert bg.get_task(lambda: make_car()).id == "custom-env"


def test_evaluate_on_a_callable_is_a_plain_step_loop():
    seeds = [0, 1, 2, 3, 7, 11]
    expected = [plain_loop(POLICY, make_car, s) for s in seeds]
    assert bg.evaluate(POLICY, make_car, seeds=seeds)[0].tolist() == expected
    assert bg.trace(POLICY, make_car, seed=7).episode_return == expected[4]


def test_a_callable_without_a_time_limit_needs_one():
    spec = bg.get_task(bare_car)
    assert spec.max_episode_steps is None
    for run in (lambda: bg.evaluate(POLICY, spec, episodes=2),
                lambda: bg.trace(POLICY, spec, seed=0)):  # would never end
        with pytest.raises(bg.TaskError, match="no time limit.*max_episode_steps"):
            run()
    limited = bg.get_task(bare_car, max_episode_steps=20)
    expected = [plain_loop(POLICY, lambda: gym.wrappers.TimeLimit(MyCar(), 20), s)
                for s in range(4)]
    assert bg.evaluate(POLICY, limited, episodes=4).tolist() == [expected]
    assert len(bg.trace(POLICY, limited, seed=0, steps=5).steps) == 5


def test_a_callable_task_evolves():
    tb = bg.make_toolbox(make_car, seed=0)
    archive, logbook = bg.algorithms.basil(
        tb.population(n=10), tb, ngen=2, cxpb=0.5, mutpb=0.9, n_elites=3,
        verbose=False,
    )
    assert len(logbook) == 2 and len(archive) > 0
    best = bg.algorithms.select_final(archive, tb)
    bg.check_policy_fits(best, make_car)
    assert 0 < best.validation <= 50  # a return of this env: at most 1 a step, 50 steps


def test_the_users_names_in_parse_unparse_trace_and_export():
    spec = bg.get_task(make_car, obs_names=["position", "velocity"],
                       action_names=["left", "stay", "right"])
    text = ("if position < -0.1 then right\n"
            "elif position > 0.1 and velocity > -0.02 then left\nelse stay\n")
    policy = bg.parse(text, task=spec)
    assert policy == POLICY
    assert bg.unparse(policy, spec, names=True) == text
    assert bg.unparse(policy, spec) == bg.unparse(POLICY)
    with pytest.raises(bg.PolicySyntaxError):
        bg.parse(text)  # the names belong to the task
    episode = bg.trace(policy, spec, seed=3, steps=4)
    lines = episode.format().splitlines()  # the trace keeps the spec and its names
    assert lines[0].startswith("step 0: position=")
    assert re.search(r"-> (left|stay|right)", lines[0])
    assert "`position > 0.1` and `velocity > -0.02`, then **left**" in export.to_markdown(
        policy, spec)
    assert "**right**" in export.to_markdown(policy, spec)
    namespace: dict = {}
    exec(export.to_python(policy, spec), namespace)
    env = make_car()
    obs, _ = env.reset(seed=5)
    for _ in range(20):
        assert namespace["act"](obs) == policy.act(obs)
        obs, *_ = env.step(policy.act(obs))
    usage = bg.rule_usage(policy, spec, episodes=3)
    assert "position < -0.1 -> right" in usage.format()


def test_get_tasks_time_limit_holds_in_every_env_it_makes():
    spec = bg.get_task("CartPole-v1", max_episode_steps=20)
    policy = bg.parse("if s[2] > -0.02 and s[3] > -0.3 then 1 else 0")
    assert spec.make_env().spec.max_episode_steps == 20
    assert bg.evaluate(policy, spec, seeds=[1]).tolist() == [[20.0]]
    assert len(bg.trace(policy, spec, seed=1).steps) == 20


def test_the_documented_best_return_holds_only_for_the_env_as_registered():
    assert bg.get_task("CartPole-v1").max_return == 500.0
    assert bg.get_task("CartPole-v1", max_episode_steps=500).max_return == 500.0
    for spec in (bg.get_task("CartPole-v1", max_episode_steps=1000),
                 bg.get_task("CartPole-v1", env_kwargs={"max_episode_steps": 1000}),
                 bg.get_task("CartPole-v1", env_kwargs={"sutton_barto_reward": True})):
        assert spec.max_return is None  # the search has no return to stop at
        assert bg.search.toolbox.task_profile(spec).max_return is None
    policy = bg.parse("if s[2] > -0.02 and s[3] > -0.3 then 1 else 0")
    longer = bg.get_task("CartPole-v1", max_episode_steps=1000)
    assert bg.evaluate(policy, longer, seeds=[1]).max() > 500  # 500 is no bound there


def test_the_gymnasium_backend_is_the_native_kernel():
    policy = bg.parse("if s[2] > -0.02 and s[3] > -0.3 then 1 elif s[3] > 0.6 then 1 else 0")
    native = bg.evaluate(policy, "CartPole-v1", episodes=20, seed=100)
    through_gymnasium = bg.evaluate(policy, "CartPole-v1", episodes=20, seed=100,
                                    backend="gymnasium")
    assert np.array_equal(native, through_gymnasium) and native.std() > 0


# -- defaults derived from what the task's own rollouts show ---------------------------


class QuietCar(MyCar):
    """MyCar that rewards nothing."""

    def step(self, action):
        obs, _, terminated, truncated, info = super().step(action)
        return obs, 0.0, terminated, truncated, info


@pytest.mark.parametrize("scale", [0.01, 100.0])
def test_lambda_is_a_share_of_the_return_scale_in_any_units(scale):
    plain = bg.get_task(make_car)
    scaled = bg.get_task(lambda: gym.wrappers.TimeLimit(MyCar(reward_scale=scale), 50),
                         name="scaled_car")
    assert tasks.return_scale(plain) == pytest.approx(50 * tasks.probe_task(plain).step_reward)
    assert tasks.return_scale(scaled) == pytest.approx(scale * tasks.return_scale(plain))
    lam, scaled_lam = (bg.make_toolbox(t).config["lam"] for t in (plain, scaled))
    assert lam == tasks.two_digits(tasks.LAM_SHARE * tasks.return_scale(plain)) > 0
    assert scaled_lam == pytest.approx(scale * lam, rel=1e-12)  # the same two digits
    # the same probe states: the same threshold sets whatever the rewards' units
    assert bg.threshold_sets(plain) == bg.threshold_sets(scaled)


@pytest.mark.parametrize("digits", ["1.25", "3.35", "4.65", "4.62", "9.94", "7.0", "1.05"])
def test_two_digits_rounds_alike_in_any_power_of_ten(digits):
    from decimal import Decimal

    expected = float(Decimal(digits).quantize(Decimal("0.1"), rounding="ROUND_HALF_EVEN"))
    for exponent in range(-6, 6):
        x = float(Decimal(digits).scaleb(exponent))
        assert tasks.two_digits(x) == pytest.approx(expected * 10.0 ** exponent, rel=1e-12)


def test_a_sparse_reward_is_scaled_by_its_returns_and_no_reward_gives_no_penalty():
    # CartPole with Sutton and Barto's reward: 0 a step, -1 on failure (a callable: no
    # documented profile), then a car that rewards nothing
    sparse = bg.get_task(lambda: gym.make("CartPole-v1", sutton_barto_reward=True),
                         name="sparse_pole")
    assert tasks.probe_task(sparse).step_reward == 0.0
    assert tasks.return_scale(sparse) == 1.0 and tasks.derived_lam(sparse) == 0.00025
    quiet = bg.get_task(lambda: gym.wrappers.TimeLimit(QuietCar(), 50), name="quiet_car")
    assert tasks.return_scale(quiet) == 0.0 and bg.make_toolbox(quiet).config["lam"] == 0.0


def test_documented_tasks_keep_their_lambda_and_gymnasium_envs_validate_by_steps():
    from basil_gp.search.toolbox import task_defaults

    assert [task_defaults(t)["lam"] for t in ("CartPole-v1", "MountainCar-v0",
                                              "Acrobot-v1", "LunarLander-v3")] == [
        1.0, 0.5, 0.25, 0.5]
    assert bg.make_toolbox("CartPole-v1", lam=3.0).config["lam"] == 3.0  # the user's word
    # a validation runs at most VALIDATION_STEPS steps, within VALIDATION_RANGE episodes
    assert task_defaults("LunarLander-v3")["validation_episodes"] == 200  # 1,000 steps
    assert task_defaults(make_car)["validation_episodes"] == 1000  # 50 steps: the most
    forced = bg.get_task("CartPole-v1", env_kwargs={"max_episode_steps": 400})
    assert task_defaults(forced)["validation_episodes"] == 500
    # a native task: the schema's 1,000, or what its profile documents
    assert task_defaults("MountainCar-v0")["validation_episodes"] == 1000
    assert task_defaults("Acrobot-v1")["validation_episodes"] == 3000


def test_a_documented_lambda_follows_keyword_arguments_that_rescale_the_returns():
    from basil_gp.search.toolbox import task_defaults

    def lam(**kwargs):
        return task_defaults(bg.get_task("CartPole-v1", env_kwargs=kwargs))["lam"]

    # Sutton and Barto's reward: returns of 0 or -1 rather than up to 500
    assert lam(sutton_barto_reward=True) == pytest.approx(1.0 * 1 / 500)
    assert lam(max_episode_steps=2000) == 4.0  # four times the return scale
    assert lam(max_episode_steps=1000) == 1.0  # twice: within RESCALE_FACTOR, as documented
    assert task_defaults(bg.get_task("CartPole-v1", max_episode_steps=2000))["lam"] == 4.0
    assert lam() == 1.0
    assert bg.make_toolbox(bg.get_task("CartPole-v1", env_kwargs={"sutton_barto_reward": True}),
                           lam=0.5).config["lam"] == 0.5  # the user's word


def test_evolve_prints_the_derived_lambda_and_its_reason(in_user_dir):
    from basil_gp.app.cli import _settings_line
    from basil_gp.app.config import RunConfig

    line = _settings_line(RunConfig(env="my_envs:MyCar-v0").with_defaults())
    scale = tasks.return_scale(bg.get_task("my_envs:MyCar-v0"))
    lam = tasks.derived_lam(bg.get_task("my_envs:MyCar-v0"))
    assert f"lam {lam} (0.025 % of the return scale {scale:.3g})" in line
    assert "validation_episodes 1000" in line
    given = _settings_line(RunConfig(env="my_envs:MyCar-v0", lam=0.2).with_defaults())
    assert "lam 0.2," in given and "return scale" not in given
    sparse = RunConfig(env="CartPole-v1", env_kwargs={"sutton_barto_reward": True})
    assert ("lam 0.002 (CartPole-v1's documented 1.0 scaled by the return scale, 500 as "
            "registered, 1 here)") in _settings_line(sparse.with_defaults())
