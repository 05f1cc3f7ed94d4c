"""Configs: loading, presets, overrides, errors that name the key, the resolved config round trip."""

import dataclasses
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, strategies as st

from archsim.core.config import (ACCUM_PRESETS, Config, config_from_dict, load_config, parse_override, section_fields,
                            sections, to_toml)
from archsim.core.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
VGX = ROOT / "configs" / "vgx.toml"


def write(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_vgx_config_models_the_vgx_with_multibuffer():
    cfg = load_config(VGX)
    assert cfg.machine.name == "vgx"
    assert (cfg.framebuffer.width, cfg.framebuffer.height, cfg.framebuffer.depth_bits) == (1280, 1024, 24)
    assert cfg.accum.implementation == "hardware"
    assert (cfg.accum.bits, cfg.accum.signed, cfg.accum.weight_min, cfg.accum.weight_max) == (16, True, -256, 256)


def test_every_number_in_the_shipped_configs_cites_a_source_or_says_estimate():
    for path in (ROOT / "configs").glob("*.toml"):
        for n, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            if "=" not in code:
                continue
            value = tomllib.loads(f"v = {code.split('=', 1)[1].strip()}")["v"]
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                comment = line.split("#", 1)[1] if "#" in line else ""
                assert "source:" in comment or "estimate" in comment, f"{path.name}:{n}: {line.strip()}"


def test_every_field_has_a_unit_and_a_one_line_doc():
    for name, cls in sections().items():
        for f, t in section_fields(cls):
            assert f.metadata["unit"], f"{name}.{f.name} has no unit"
            doc = f.metadata["doc"]
            assert doc and "\n" not in doc, f"{name}.{f.name} needs a one-line doc"
            assert t in (int, float, bool, str)


def test_configs_are_frozen():
    cfg = load_config(VGX)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.accum.bits = 24


def test_unknown_key_names_file_line_dotted_key_and_closest_match(tmp_path):
    p = write(tmp_path, "[accum]\nbits = 16\nsinged = true\n")
    with pytest.raises(ConfigError) as e:
        load_config(p)
    msg = str(e.value)
    assert "c.toml:3" in msg and "accum.singed" in msg and "did you mean 'signed'" in msg


def test_unknown_section_suggests_the_closest(tmp_path):
    with pytest.raises(ConfigError, match=r"c.toml:1: unknown section or key 'acum' \(did you mean 'accum'\?\)"):
        load_config(write(tmp_path, "[acum]\nbits = 16\n"))


@pytest.mark.parametrize("text,match", [
    ("[accum]\nbits = \"16\"\n", r"c.toml:2: accum.bits: expected an integer, got \"16\""),
    ("[accum]\nbits = 20\n", r"accum.bits: expected one of 12, 16, 24, 32, got 20"),
    ("[accum]\nsigned = 1\n", r"accum.signed: expected true or false, got 1"),
    ("[framebuffer]\nwidth = 0\n", r"c.toml:2: framebuffer.width: expected a value in \[1, 8192\] pixels, got 0"),
    ("[framebuffer]\nwidth = 12.5\n", r"framebuffer.width: expected an integer, got 12.5"),
    ("[accum]\nrounding = \"nearest\"\n", r"accum.rounding: expected one of .* got \"nearest\" \(did you mean"),
    ("[accum]\npreset = \"papr\"\n", r"accum.preset: expected one of \"vgx\", \"paper\", \"gl-mesa\", \"re-12\", \"re-24\", got \"papr\""
                                    r" \(did you mean 'paper'\?\)"),
    ("[accum]\nweight_max = 300\n", r"accum.weight_max: expected a value in \[0.0, 256.0\], got 300.0"),
    ("accum = 3\n", r"accum: expected a \[accum\] table"),
    ("[accum\n", r"not valid TOML"),
    ("[accum]\ncolour_frac_bits = 8\n", r"accum.colour_frac_bits: must leave room for 8-bit colour in 16 signed"),
    ("[accum]\npreset = \"gl-mesa\"\noverflow = \"saturate\"\n",
     r"c.toml:3: accum.overflow: must be \"wrap\" with arithmetic = \"mesa-float32\""),
    ("[image_engine]\nclock_mhz = 10.0001\n", r"c.toml:2: image_engine.clock_mhz: must be a whole number of kHz"),
    ("[span_processor]\nfragment_cycles = -1\n", r"span_processor.fragment_cycles: expected a value >= 0.0 cycles"),
])
def test_type_range_and_choice_errors_name_the_field(tmp_path, text, match):
    with pytest.raises(ConfigError, match=match):
        load_config(write(tmp_path, text))


def test_missing_file_and_bad_inherits(tmp_path):
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(tmp_path / "nope.toml")
    a = write(tmp_path, 'inherits = "b.toml"\n', "a.toml")
    write(tmp_path, 'inherits = "a.toml"\n', "b.toml")
    with pytest.raises(ConfigError, match="inherits itself"):
        load_config(a)
    with pytest.raises(ConfigError, match="inherits: no such config file"):
        load_config(write(tmp_path, 'inherits = "missing.toml"\n', "m.toml"))


def test_presets_then_file_keys_then_overrides(tmp_path):
    p = write(tmp_path, '[accum]\npreset = "paper"\nweight_frac_bits = 12\n')
    cfg = load_config(p)
    assert cfg.accum.signed is False  # from the preset
    assert cfg.accum.weight_frac_bits == 12  # the file's key beats the preset
    cfg = load_config(p, ["accum.weight_frac_bits=8", "accum.bits=24"])
    assert (cfg.accum.weight_frac_bits, cfg.accum.bits) == (8, 24)
    for name, values in ACCUM_PRESETS.items():
        acc = load_config(p, [f"accum.preset={name}", "accum.weight_frac_bits=16"]).accum
        assert all(getattr(acc, k) == v for k, v in values.items()), name


def test_inherits_reads_the_parent_first(tmp_path):
    write(tmp_path, '[machine]\nname = "parent"\n[accum]\nbits = 24\n', "parent.toml")
    child = write(tmp_path, 'inherits = "parent.toml"\n[machine]\nname = "child"\n', "child.toml")
    cfg = load_config(child)
    assert (cfg.machine.name, cfg.accum.bits) == ("child", 24)
    bad = write(tmp_path, 'inherits = "parent.toml"\n[accum]\nbitz = 3\n', "bad.toml")
    with pytest.raises(ConfigError, match=r"bad.toml:3: unknown key accum.bitz \(did you mean 'bits'\?\)"):
        load_config(bad)


def test_override_errors_name_the_override():
    with pytest.raises(ConfigError, match=r"--set accum.bits=20: accum.bits: expected one of"):
        load_config(VGX, ["accum.bits=20"])
    with pytest.raises(ConfigError, match=r"--set accum.bitz=24: unknown key accum.bitz \(did you mean 'bits'\?\)"):
        load_config(VGX, ["accum.bitz=24"])
    with pytest.raises(ConfigError, match=r"--set bits: expected SECTION.KEY=VALUE"):
        load_config(VGX, ["bits"])
    with pytest.raises(ConfigError, match=r"--set a.b.c=1: expected SECTION.KEY=VALUE with one dot"):
        load_config(VGX, ["a.b.c=1"])
    assert parse_override("machine.name=my vgx") == ("machine", "name", "my vgx")
    assert parse_override("accum.signed=false") == ("accum", "signed", False)


def test_resolved_config_reloads_to_the_same_config(tmp_path):
    cfg = load_config(VGX, ["accum.preset=paper", "accum.bits=24"])
    text = to_toml(cfg, "a header\nover two lines")
    assert tomllib.loads(text)  # valid TOML
    p = write(tmp_path, text, "resolved.toml")
    assert load_config(p) == cfg
    assert "# bits per component (R, G, B, A each) [bits]" in text


accum_overrides = st.fixed_dictionaries({}, optional={
    "bits": st.sampled_from([12, 16, 24, 32]), "signed": st.booleans(), "weight_frac_bits": st.integers(0, 20),
    "weight_min": st.floats(-256, 0), "scale_max": st.floats(0, 65536), "rounding": st.sampled_from(
        ["truncate", "floor", "nearest-even", "nearest-away", "nearest-up"]),
    "overflow": st.sampled_from(["wrap", "saturate"]), "preset": st.sampled_from(["vgx", "paper"]),
})


@given(accum_overrides)
def test_resolved_config_round_trip_for_any_valid_config(tmp_path_factory, over):
    cfg = config_from_dict({"accum": over})
    path = tmp_path_factory.mktemp("rt") / "r.toml"
    path.write_text(to_toml(cfg))
    assert load_config(path) == cfg


def test_default_config_is_the_dataclass_defaults_plus_the_default_preset():
    cfg = config_from_dict({})
    assert isinstance(cfg, Config)
    assert cfg.accum.preset == "vgx" and cfg.accum.bits == ACCUM_PRESETS["vgx"]["bits"]


def test_every_preset_value_cites_a_source_or_says_estimate():
    from archsim.core.config import ACCUM_PRESET_NOTES, AccumConfig

    settable = {f.name for f, _ in section_fields(AccumConfig)} - {"implementation", "preset"}
    for name, notes in ACCUM_PRESET_NOTES.items():
        assert set(notes) == settable, f"preset {name} must set every arithmetic field"
        for key, (_, note) in notes.items():
            assert "source:" in note or "estimate" in note or "not used" in note, f"{name}.{key}: {note}"


def test_preset_override_swaps_the_arithmetic_of_a_shipped_config():
    assert load_config(VGX, ["accum.preset=paper"]).accum.signed is False
    assert load_config(VGX, ["accum.preset=gl-mesa"]).accum.arithmetic == "mesa-float32"


def test_subpixel_and_iteration_bits_share_the_slope_headroom():
    assert load_config(VGX, ["geometry.subpixel_bits=8", "raster.iter_frac_bits=12"]).geometry.subpixel_bits == 8
    with pytest.raises(ConfigError, match=r"--set raster.iter_frac_bits=13: geometry.subpixel_bits \+ "
                                          r"raster.iter_frac_bits must be at most 20 .* got 8 \+ 13"):
        load_config(VGX, ["geometry.subpixel_bits=8", "raster.iter_frac_bits=13"])


def test_costs_written_with_17_significant_digits_load_and_lay_out(tmp_path):
    # as a script computing them writes them: exact fractions whose denominators multiply past int64
    from archsim.timing.topology import MAX_COST_DENOMINATOR, layout

    p = tmp_path / "c.toml"
    p.write_text(f'inherits = "{VGX}"\n[geometry_engine]\nvertex_cycles = 16.000000000000004\n'
                 "light_cycles = 5.000000000000001\n[image_engine]\nfragment_cycles = 1.0000000000000002\n"
                 "depth_access_cycles = 0.7500000000000001\n[host]\nbus_bytes_per_cycle = 4.000000000000001\n"
                 "memory_bytes_per_cycle = 2.0000000000000004\n")
    lay = layout(load_config(p))
    for name, costs in lay.costs.items():
        assert costs.denominator <= MAX_COST_DENOMINATOR, name
        assert all(abs(q) < 2**62 for q in costs.q.values()), name
    ge = lay.costs["geometry_engine"]
    assert ge.q["vertex"] / ge.denominator == pytest.approx(16.0)


@pytest.mark.parametrize("body, match", [
    ("[geometry_engine]\nvertex_cycles = inf\n", r"c\.toml:3: geometry_engine\.vertex_cycles: expected a finite number"),
    ("[image_engine]\nfragment_cycles = 1e300\n", r"c\.toml:3: image_engine\.fragment_cycles: must be at most MAX_COST"),
    ("[host]\nbus_bytes_per_cycle = 1e300\n[geometry_engine]\nvertex_cycles = inf\n", r"c\.toml:5: geometry_engine\.vertex_cycles: expected a finite"),
    ("accum.bitz = 3\n", r"c\.toml:2: unknown key accum\.bitz"),
    ("[[accum]]\nbits = 16\n", r"c\.toml:2: accum: expected a \[accum\] table"),
    ("[accum]\nbits = = 3\n", r"c\.toml:3:8: not valid TOML: Invalid value"),
])
def test_values_and_toml_errors_name_the_line(tmp_path, body, match):
    p = tmp_path / "c.toml"
    p.write_text(f'inherits = "{VGX}"\n' + body)
    with pytest.raises(ConfigError, match=match):
        load_config(p)


def test_a_huge_rate_is_a_tiny_cost_not_an_error(tmp_path):
    from archsim.timing.topology import MAX_COST_DENOMINATOR, layout

    p = tmp_path / "c.toml"
    p.write_text(f'inherits = "{VGX}"\n[host]\nbus_bytes_per_cycle = 1e300\nmemory_bytes_per_cycle = 1e9\n')
    host = layout(load_config(p)).costs["host"]
    assert host.denominator <= MAX_COST_DENOMINATOR and host.q["vertex"] == 0 and host.cycles(host.q["vertex"]) == 1
