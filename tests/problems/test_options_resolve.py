"""problems.options.resolve: the one place where the spec's options and a caller's meet (CLI, API,
solver), nested or dotted keys alike, every problem at its path."""

from __future__ import annotations

import pytest

from problems import SpecError, library
from problems.options import Options, dotted, resolve


def test_the_spec_options_with_nested_and_dotted_keys_on_top():
    spec = library.get("flight-level-climb")
    assert spec.options.nlp.control_regularization == 1e-6  # the spec's own
    opts = resolve(spec, {"mesh": {"tolerance": 1e-7}, "nlp.tolerance": 1e-9, "minlp.starts": 3})
    assert (opts.mesh.tolerance, opts.nlp.tolerance, opts.minlp.starts) == (1e-7, 1e-9, 3)
    assert opts.nlp.control_regularization == 1e-6  # kept: only what is given changes
    assert resolve(spec, {"mesh": {}}) == resolve(spec) == spec.options  # an empty group changes nothing
    assert resolve(None, {"mesh.max_iterations": 2}).mesh.max_iterations == 2  # no spec: the defaults
    given = Options(mesh={"tolerance": 1e-5})
    assert resolve(spec, given) is given


def test_every_problem_at_its_path():
    with pytest.raises(SpecError) as err:
        resolve(library.get("brachistochrone"), {"mesh": {"tolerence": 1e-7}, "nlp.tolerance": 2, "bogus": 1})
    found = {i.path: i.message for i in err.value.issues}
    assert found.keys() == {"options.mesh.tolerence", "options.nlp.tolerance", "options.bogus"}
    assert found["options.mesh.tolerence"] == "unknown option (did you mean 'tolerance'?)"
    assert found["options.bogus"] == "unknown option"
    with pytest.raises(SpecError) as err:
        resolve(library.get("brachistochrone"), {"mesh.estimate": False, "mesh.max_iterations": 3})
    (issue,) = err.value.issues
    assert issue.path == "options.mesh.estimate" and issue.message.startswith("mesh.estimate = false needs")


def test_dotted_keys():
    assert dotted({"mesh": {"tolerance": 1e-7, "max_iterations": 3}, "nlp.tolerance": 1e-9, "limits": {}}) == {
        "mesh.tolerance": 1e-7, "mesh.max_iterations": 3, "nlp.tolerance": 1e-9}


@pytest.mark.parametrize("key, hint", [
    ("mesh.tolerence", "mesh.tolerence: unknown option (did you mean 'tolerance'?)"),
    ("nlp.max_iteration", "nlp.max_iteration: unknown option (did you mean 'max_iterations'?)"),
    ("meshh.tolerance", "meshh: unknown option (did you mean 'mesh'?)"),
    ("scalng", "scalng: unknown option (did you mean 'scaling'?)"),
    ("mesh.tolerance.x", "mesh.tolerance: Input should be a valid number"),  # a value, not a group
])
def test_an_unknown_option_key_gets_the_closest_of_its_group(key, hint):
    """The hint is looked for among the keys of the group the key is in, dotted or nested alike."""
    for given in ({key: 1e-7}, _nested(key, 1e-7)):
        with pytest.raises(SpecError) as err:
            resolve(None, given)
        (issue,) = err.value.issues
        assert str(issue).startswith(f"options.{hint}")


def _nested(key: str, value: object) -> dict:
    *groups, last = key.split(".")
    out: dict = {last: value}
    for g in reversed(groups):
        out = {g: out}
    return out
