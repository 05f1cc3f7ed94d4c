"""hashed_once: a frozen state's hash, kept."""

import dataclasses

from hypothesis import given, strategies as st

from archsim.core.frozen import hashed_once
from archsim.units.geometry_engine.lighting import Light, Material
from archsim.units.image_engine import FragmentState


@given(st.booleans(), st.integers(0, 255), st.tuples(*[st.booleans()] * 4), st.floats(0, 128))
def test_a_states_hash_is_its_fields_hash_kept_and_a_changed_state_has_its_own(depth, ref, mask, shininess):
    """Equal states hash alike (as a dict key must), the value is the fields' tuple's hash (the generated
    __hash__'s), kept on the object after the first call; a replaced state hashes its own fields."""
    state = FragmentState(depth_test=depth, stencil_ref=ref, colour_mask=mask)
    twin = FragmentState(depth_test=depth, stencil_ref=ref, colour_mask=mask)
    assert FragmentState.__hash__ is hashed_once and Light.__hash__ is hashed_once
    assert hash(state) == hash(twin) == hash(dataclasses.astuple(state)) and state.__dict__["_hash"] == hash(state)
    other = dataclasses.replace(state, stencil_ref=(ref + 1) % 256)
    assert "_hash" not in other.__dict__ and hash(other) == hash(dataclasses.astuple(other))
    assert {state: 1}[twin] == 1 and other != state
    m = Material(shininess=shininess)
    assert hash(m) == hash(Material(shininess=shininess)) == hash(tuple(getattr(m, f.name) for f in dataclasses.fields(m)))
