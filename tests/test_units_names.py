"""Units through BaseUnit, SSP parameter units and enumerations, connection transformations in
TOML, and FMI names of any form (structured, with spaces, commas and quotes) in connections,
records and the results files.

The FMUs are the project's own test FMUs (``cosim.fmus.testmodels``: the feedthrough model, whose
outputs copy their inputs), with their ``modelDescription.xml`` rewritten in a copy where a
test needs units or other names: the binary works by value reference, so neither matters to it.
"""

from __future__ import annotations

import dataclasses
import math
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pytest
from conftest import shared_test_fmu

from cosim.fmi import resolve_fmus, validate_with_fmus
from cosim.fmi.variables import UnitDef, conversion, convert_value, resolve_units
from cosim.fmus.testmodels.build import build_test_fmu
from cosim.results import csv_header, load_run, write_run
from cosim.run import LocalBackend, Master
from cosim.run.native import NativeBackend
from cosim.runfolder import parse_header, read_rows, split_header
from cosim.spec import ScenarioError, load_scenario
from cosim.spec.scenario import Connection, parse_connection, parse_scenario, quote_name
from cosim.ssp import export_ssp

RPM = 2 * math.pi / 60  # rad/s per rpm
#: unit name -> BaseUnit attributes
DEFS = {
    "rad/s": {"rad": 1, "s": -1},
    "rpm": {"rad": 1, "s": -1, "factor": RPM},
    "Hz": {"s": -1},
    "1/s": {"s": -1},
    "m": {"m": 1},
    "mm": {"m": 1, "factor": 0.001},
    "kg": {"kg": 1},
    "K": {"K": 1},
    "degC": {"K": 1, "offset": 273.15},
}
IN, OUT = "float64_continuous_in", "float64_continuous_out"


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_CACHE_DIR", str(tmp_path / "cache"))


@pytest.fixture(scope="module")
def feedthrough(tmp_path_factory) -> Path:
    return shared_test_fmu(tmp_path_factory, "feedthrough", 2, ("cs",))


def rewrite(fmu: Path, out: Path, units=None, rename=None, defs=()) -> Path:
    """A copy of the FMI 2.0 FMU ``fmu`` at ``out``: variables given a unit (name -> unit),
    renamed (name -> new name), and the units ``defs`` (names of ``DEFS``) defined."""
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                for var, unit in (units or {}).items():
                    j = text.index("<Real", text.index(f'name="{var}"'))
                    text = text[: j + 5] + f" unit={quoteattr(unit)}" + text[j + 5 :]
                for old, new in (rename or {}).items():
                    text = text.replace(f'name="{old}"', f"name={quoteattr(new)}", 1)
                if defs:
                    units_xml = "".join(_unit_xml(n) for n in defs)
                    k = text.index("<TypeDefinitions")
                    defs_xml = f"<UnitDefinitions>{units_xml}</UnitDefinitions>\n  "
                    text = text[:k] + defs_xml + text[k:]
                data = text.encode()
            zout.writestr(item, data)
    return out


def _unit_xml(name: str) -> str:
    attrs = " ".join(f'{k}="{v!r}"' for k, v in DEFS[name].items())
    return f"<Unit name={quoteattr(name)}><BaseUnit {attrs}/></Unit>"


def scenario_text(tmp_path, components: dict, connections: list[str], record=(), stop=0.01):
    lines = [
        'name = "units"',
        "step = 0.001",
        f"stop_time = {stop}",
        f'output = "{(tmp_path / "out").as_posix()}"',
        "connections = [",
        *(f"  {c}," for c in connections),
        "]",
        "record = [" + ", ".join(record) + "]",
    ]
    for name, (fmu, params) in components.items():
        lines += [f"[components.{name}]", f'fmu = "{Path(fmu).as_posix()}"']
        if params:
            lines.append("parameters = { " + ", ".join(f'{k} = {v!r}' for k, v in params.items())
                         + " }")  # fmt: skip
    return "\n".join(lines) + "\n"


def scenario(tmp_path, components, connections, record=(), stop=0.01):
    text = scenario_text(tmp_path, components, connections, record, stop)
    path = tmp_path / "units.toml"
    path.write_text(text)
    return parse_scenario(text, path)


def run(sc, backend=LocalBackend):
    """The run as ``cosim run`` makes it: validated, units resolved, then stepped."""
    paths = resolve_fmus(sc)
    descriptions = validate_with_fmus(sc, paths)
    resolved = resolve_units(sc, descriptions)
    rec = Master(resolved, backend(resolved, paths, descriptions)).run()
    assert rec.ok, rec.error
    return resolved, rec


def line_of(text: str, needle: str) -> int:
    return next(i for i, ln in enumerate(text.splitlines(), 1) if needle in ln)


# --------------------------------------------------------------------------- unit algebra
def test_conversions_through_base_units():
    u = {n: UnitDef.from_base(n, d) for n, d in DEFS.items()}
    assert conversion(u["Hz"], u["1/s"]) == (1.0, 0.0)  # same exponents, factor 1: nothing
    a, b = conversion(u["rad/s"], u["rpm"])
    assert a == pytest.approx(1 / RPM, rel=1e-15) and b == 0.0
    assert conversion(u["m"], u["mm"]) == (1000.0, 0.0)
    assert convert_value(500.0, u["mm"], u["m"]) == 0.5
    a, b = conversion(u["degC"], u["K"])
    assert (a, b) == (1.0, 273.15)
    assert conversion(u["degC"], u["K"], relative=True) == (1.0, 0.0)  # a difference
    assert convert_value(10.0, u["degC"], u["K"], relative=True) == 10.0
    with pytest.raises(ValueError, match="m is m, kg is kg"):
        conversion(u["m"], u["kg"])
    assert UnitDef.from_base("N.m", {"kg": 1, "m": 2, "s": -2}).si == "kg m2 s-2"


# --------------------------------------------------------------------------- units of connections
def _pair(feedthrough, tmp_path, out_unit, in_unit, defs=tuple(DEFS)):
    a = rewrite(feedthrough, tmp_path / "a.fmu", units={OUT: out_unit}, defs=defs)
    b = rewrite(feedthrough, tmp_path / "b.fmu", units={IN: in_unit}, defs=defs)
    return {"a": (a, {IN: 10.0}), "b": (b, {})}


@pytest.mark.parametrize(("out_unit", "in_unit", "expected"), [
    ("rad/s", "rpm", 10.0 / RPM),
    ("m", "mm", 10000.0),
    ("Hz", "1/s", 10.0),
    ("degC", "K", 283.15),
])  # fmt: skip
def test_connected_units_are_converted(feedthrough, tmp_path, out_unit, in_unit, expected):
    comps = _pair(feedthrough, tmp_path, out_unit, in_unit)
    sc = scenario(tmp_path, comps, [f'"a.{OUT} -> b.{IN}"'], [f'"b.{OUT}"'])
    resolved, rec = run(sc)
    c = resolved.connections[0]
    if expected == 10.0:  # Hz -> 1/s: no conversion to fold in
        assert resolved is sc and not c.transformed and c.units is None
    else:
        assert c.units == (out_unit, in_unit) and c.given == (1.0, 0.0)
    got = rec.column(f"b.{OUT}")[-1]
    assert got == pytest.approx(expected, rel=1e-14)
    # the native loop applies the same folded factor and offset
    _, native = run(sc, NativeBackend)
    assert native.column(f"b.{OUT}")[-1] == got
    assert resolve_units(resolved, validate_with_fmus(resolved, resolve_fmus(resolved))) \
        is resolved  # idempotent  # fmt: skip


def test_an_explicit_transformation_applies_to_the_converted_value(feedthrough, tmp_path):
    comps = _pair(feedthrough, tmp_path, "m", "mm")
    conn = f'{{ connect = "a.{OUT} -> b.{IN}", factor = 2.0, offset = 3.0 }}'
    sc = scenario(tmp_path, comps, [conn], [f'"b.{OUT}"'])
    resolved, rec = run(sc)
    c = resolved.connections[0]
    assert (c.factor, c.offset, c.given, c.written) == (2000.0, 3.0, (2.0, 3.0), (2.0, 3.0))
    assert rec.column(f"b.{OUT}")[-1] == 2.0 * (10.0 * 1000.0) + 3.0  # SSP: convert first


def test_different_exponents_are_a_unit_mismatch_on_one_line(feedthrough, tmp_path):
    comps = _pair(feedthrough, tmp_path, "m", "kg")
    sc = scenario(tmp_path, comps, [f'"a.{OUT} -> b.{IN}"'])
    with pytest.raises(ScenarioError) as err:
        validate_with_fmus(sc, resolve_fmus(sc))
    text = (tmp_path / "units.toml").read_text()
    assert err.value.line == line_of(text, f"a.{OUT} -> b.{IN}")
    msg = str(err.value)
    assert "\n" not in msg and "unit mismatch" in msg and "in m," in msg and "in kg" in msg
    assert "base units m against kg" in msg


def test_a_unit_without_base_unit_is_compared_by_name(feedthrough, tmp_path):
    comps = _pair(feedthrough, tmp_path, "m", "mm", defs=("m",))
    sc = scenario(tmp_path, comps, [f'"a.{OUT} -> b.{IN}"'])
    with pytest.raises(ScenarioError, match=r"unit mismatch .*\(no BaseUnit definition of 'mm'"):
        validate_with_fmus(sc, resolve_fmus(sc))
    # a transformation of its own is the conversion, as before
    sc = scenario(tmp_path, comps, [f'{{ connect = "a.{OUT} -> b.{IN}", factor = 1000.0 }}'],
                  [f'"b.{OUT}"'])  # fmt: skip
    resolved, rec = run(sc)
    assert resolved.connections[0].units is None
    assert rec.column(f"b.{OUT}")[-1] == 10000.0


def test_suppressed_unit_conversion_neither_converts_nor_compares(feedthrough, tmp_path):
    comps = _pair(feedthrough, tmp_path, "m", "kg")
    conn = f'{{ connect = "a.{OUT} -> b.{IN}", suppress_unit_conversion = true }}'
    sc = scenario(tmp_path, comps, [conn], [f'"b.{OUT}"'])
    resolved, rec = run(sc)
    assert rec.column(f"b.{OUT}")[-1] == 10.0
    comps = _pair(feedthrough, tmp_path, "m", "mm")
    conn = f'{{ connect = "a.{OUT} -> b.{IN}", factor = 0.5, suppress_unit_conversion = true }}'
    resolved, rec = run(scenario(tmp_path, comps, [conn], [f'"b.{OUT}"']))
    assert rec.column(f"b.{OUT}")[-1] == 5.0  # the transformation instead of the conversion


# --------------------------------------------------------------------------- TOML syntax
def test_connection_tables_and_quoted_names_parse(tmp_path):
    text = scenario_text(tmp_path, {"a": ("a.fmu", {}), "b": ("b.fmu", {})}, [
        '"a.y -> b.u"',
        "\"a.'der(x)' ~> b.'m.x[1,2]'\"",
        "'a.\"q\" -> b.v'",
        "{ connect = \"a.'my var' -> b.'it''s'\", factor = 2, offset = -1.5 }",
        '{ connect = "a.w -> b.omega", suppress_unit_conversion = true }',
    ], record=["\"a.'m.x[1,2]'\"", '"a.der(y)"', "\"b.'a, b'\""])  # fmt: skip
    sc = parse_scenario(text, tmp_path / "s.toml")
    c = sc.connections
    assert (c[0].output, c[0].input, c[0].transformed) == ("y", "u", False)
    assert (c[1].output, c[1].input, c[1].delayed) == ("der(x)", "m.x[1,2]", True)
    assert (c[2].output, c[2].input) == ('"q"', "v")
    assert (c[3].output, c[3].input, c[3].factor, c[3].offset) == ("my var", "it's", 2.0, -1.5)
    assert c[4].suppress_unit_conversion and not c[3].suppress_unit_conversion
    assert sc.record == (("a", "m.x[1,2]"), ("a", "der(y)"), ("b", "a, b"))
    assert [str(x) for x in c] == ["a.y -> b.u", "a.der(x) ~> b.m.x[1,2]", 'a."q" -> b.v',
                                   "a.'my var' -> b.'it''s'", "a.w -> b.omega"]  # fmt: skip
    for x in c:  # str() reads back as the same connection
        assert parse_connection(str(x))[:4] == (x.source, x.output, x.target, x.input)
    assert quote_name("a b") == "'a b'" and quote_name("x->y") == "'x->y'"
    assert quote_name("") == "''" and quote_name("der(x)") == "der(x)"


@pytest.mark.parametrize(("entry", "message"), [
    ('{ connect = "a.y -> b.u", gain = 2.0 }', "unknown key 'gain' in a connection table"),
    ('{ connect = "a.y -> b.u", factor = "2" }', "factor must be a finite number, got '2'"),
    ('{ connect = "a.y -> b.u", offset = nan }', "offset must be a finite number"),
    ('{ connect = "a.y -> b.u", factor = true }', "factor must be a finite number"),
    ('{ connect = "a.y -> b.u", suppress_unit_conversion = 1 }',
     "suppress_unit_conversion must be true or false"),
    ("{ factor = 2.0 }", "a connection table needs connect"),
    ("\"a.'y -> b.u\"", "malformed connection"),
    ("\"a.'' -> b.u\"", "empty variable name"),
    ("3", "connection must be a string"),
])  # fmt: skip
def test_bad_connection_entries_name_their_line(tmp_path, entry, message):
    text = scenario_text(tmp_path, {"a": ("a.fmu", {}), "b": ("b.fmu", {})},
                         ['"a.z -> b.z"', entry])  # fmt: skip
    with pytest.raises(ScenarioError) as err:
        parse_scenario(text, tmp_path / "s.toml")
    assert message in str(err.value)
    assert err.value.line == line_of(text, f"  {entry},")  # (not a part of the folder's name)


def test_a_bad_record_entry_names_its_line(tmp_path):
    text = scenario_text(tmp_path, {"a": ("a.fmu", {})}, [], record=["\"a.'open\""])
    with pytest.raises(ScenarioError, match="record entry must be 'component.variable'") as err:
        parse_scenario(text, tmp_path / "s.toml")
    assert err.value.line == line_of(text, "record = [")


# --------------------------------------------------------------------------- names in results
NAMES = {OUT: 'm.x[1,2]', "float64_discrete_out": 'say "hi", twice', "int32_out": "der(x)"}


def test_any_fmi_name_connects_records_and_reads_back(feedthrough, tmp_path):
    a = rewrite(feedthrough, tmp_path / "a.fmu", rename=NAMES)
    b = rewrite(feedthrough, tmp_path / "b.fmu", rename={IN: "input one", OUT: "out,1"})
    comps = {"a": (a, {IN: 2.5, "float64_discrete_in": 4.0, "int32_in": 7}), "b": (b, {})}
    sc = scenario(tmp_path, comps, ["\"a.'m.x[1,2]' -> b.'input one'\""],
                  ["\"a.'say \\\"hi\\\", twice'\"", '"a.der(x)"', "\"b.'out,1'\""])  # fmt: skip
    resolved, rec = run(sc)
    assert rec.columns == ["a.m.x[1,2]", 'a.say "hi", twice', "a.der(x)", "b.out,1"]
    assert rec.column("b.out,1")[-1] == 2.5 and rec.column("a.der(x)")[-1] == 7
    header = csv_header(rec.columns)
    assert header == 'time,"a.m.x[1,2]","a.say ""hi"", twice",a.der(x),"b.out,1"'
    out = tmp_path / "run"
    write_run(rec, out, plots=False)
    assert (out / "results.csv").read_text().split("\n", 1)[0] == header
    back = load_run(out)
    assert back.columns == rec.columns
    np.testing.assert_array_equal(back.rows, rec.rows)


def test_csv_headers_with_line_breaks_and_parquet_columns(tmp_path):
    names = ["time", "a.plain", 'a."q"', "a.x,y", "a.two\nlines"]
    line = csv_header(names[1:])
    assert parse_header(line) == names
    text = line + "\n0,1,2,3,4\n0.001,5,6,7,8\n"
    assert split_header(text) == (line, "0,1,2,3,4\n0.001,5,6,7,8\n")
    path = tmp_path / "r.csv"
    path.write_text(text)
    rows, torn, header = read_rows(path)
    assert header == names and torn == 0 and rows.tolist() == [[0, 1, 2, 3, 4],
                                                                 [0.001, 5, 6, 7, 8]]
    path.write_text(line + "\n0,1,2,3,4\nbad,row,1,1,1\n0,0,0,0,0\n")
    with pytest.raises(ValueError, match=r"r\.csv:4: bad row"):  # the header took two lines
        read_rows(path)
    # plain names: the header is what it always was
    assert csv_header(["a.y", "b.u"]) == "time,a.y,b.u"
    from cosim.runfolder import ParquetStream, read_parts

    folder = tmp_path / "p"
    s = ParquetStream(folder, fsync=False)
    s.open(line, np.array([[0.0, 1, 2, 3, 4]]))
    s.close(np.array([[0.001, 5, 6, 7, 8]]))
    rows, torn, header = read_parts(folder)
    assert header == names and rows.shape == (2, 5)


# --------------------------------------------------------------------------- SSP
NS = (
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
)


def _ssp(path: Path, fmus: dict[str, Path], connections: str, ssv: str, ssd_units="") -> Path:
    elements = "\n".join(
        f'<ssd:Component name="{n}" source="resources/{n}.fmu" '
        'type="application/x-fmu-sharedlibrary">'
        + (f'<ssd:ParameterBindings><ssd:ParameterBinding source="resources/{n}.ssv"/>'
           "</ssd:ParameterBindings>" if n == "a" else "")
        + "</ssd:Component>"
        for n in fmus
    )  # fmt: skip
    ssd = (
        f'<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription {NS} '
        'version="1.0" name="u">\n<ssd:System name="u">\n<ssd:Elements>\n'
        f"{elements}\n</ssd:Elements>\n<ssd:Connections>\n{connections}\n</ssd:Connections>\n"
        f"</ssd:System>\n{ssd_units}"
        '<ssd:DefaultExperiment startTime="0" stopTime="0.01"/>\n'
        "</ssd:SystemStructureDescription>\n"
    )
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.writestr("resources/a.ssv", ssv)
        for n, p in fmus.items():
            z.write(p, f"resources/{n}.fmu")
    return path


def _ssv(params: str, units: str = "") -> str:
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<ssv:ParameterSet {NS} version="1.0" '
            f'name="a">\n<ssv:Parameters>\n{params}\n</ssv:Parameters>\n{units}'
            "</ssv:ParameterSet>\n")  # fmt: skip


def test_ssp_parameter_units_enumerations_and_suppressed_conversion(feedthrough, tmp_path):
    # a: its input in m (the FMU defines m and mm); b: its input in kg
    a = rewrite(feedthrough, tmp_path / "fa.fmu", units={IN: "m", "float64_discrete_in": "m",
                                                         OUT: "m"}, defs=("m", "mm"))
    b = rewrite(feedthrough, tmp_path / "fb.fmu", units={IN: "kg"}, defs=("kg",))
    params = "\n".join([
        f'<ssv:Parameter name="{IN}"><ssv:Real value="500" unit="mm"/></ssv:Parameter>',
        # "cm" only in the parameter set's own units
        '<ssv:Parameter name="float64_discrete_in"><ssv:Real value="25" unit="cm"/>'
        "</ssv:Parameter>",
        '<ssv:Parameter name="enum_in"><ssv:Enumeration value="Option 2"/></ssv:Parameter>',
    ])  # fmt: skip
    units = ('<ssv:Units><ssc:Unit name="cm"><ssc:BaseUnit m="1" factor="0.01"/></ssc:Unit>'
             "</ssv:Units>\n")  # fmt: skip
    conn = (f'<ssd:Connection startElement="a" startConnector="{OUT}" endElement="b" '
            f'endConnector="{IN}" suppressUnitConversion="true"/>')  # fmt: skip
    path = _ssp(tmp_path / "u.ssp", {"a": a, "b": b}, conn, _ssv(params, units))
    sc = load_scenario(path)
    assert sc.component("a").parameters == {IN: 0.5, "float64_discrete_in": 0.25,
                                            "enum_in": "Option 2"}  # fmt: skip
    assert sc.connections[0].suppress_unit_conversion
    sc = dataclasses.replace(sc, record=(("a", "enum_out"), ("a", "float64_discrete_out"),
                                         ("b", OUT)))  # fmt: skip
    resolved, rec = run(sc)
    assert rec.column(f"a.{OUT}")[-1] == 0.5
    assert rec.column(f"b.{OUT}")[-1] == 0.5  # m into kg: suppressed, passed as it is
    assert rec.column("a.enum_out")[-1] == 2  # "Option 2" set by its name
    assert rec.column("a.float64_discrete_out")[-1] == 0.25
    # the export writes the flag back, and no folded conversion
    out = export_ssp(resolved, resolve_fmus(resolved), tmp_path / "again.ssp")
    again = load_scenario(out)
    assert again.connections[0].suppress_unit_conversion
    assert (again.connections[0].factor, again.connections[0].offset) == (1.0, 0.0)


def test_ssp_unit_errors_name_the_parameter_line(feedthrough, tmp_path):
    a = rewrite(feedthrough, tmp_path / "fa.fmu", units={IN: "m"}, defs=("m", "kg"))
    b = rewrite(feedthrough, tmp_path / "fb.fmu")
    for value, message in (('unit="kg"', "unit mismatch: parameter"),
                           ('unit="inch"', "no BaseUnit definition of 'inch'")):  # fmt: skip
        params = f'<ssv:Parameter name="{IN}">\n<ssv:Real value="1" {value}/></ssv:Parameter>'
        path = _ssp(tmp_path / "e.ssp", {"a": a, "b": b}, "", _ssv(params))
        with pytest.raises(ScenarioError) as err:
            load_scenario(path)
        assert message in str(err.value)
        assert str(err.value).startswith(f"{path}/resources/a.ssv:")
        assert err.value.line == line_of(_ssv(params), "<ssv:Real")


def test_ssp_units_converted_on_connections_and_ssd_units(feedthrough, tmp_path):
    a = rewrite(feedthrough, tmp_path / "fa.fmu", units={OUT: "rad/s", IN: "m"},
                defs=("rad/s", "m"))  # fmt: skip
    b = rewrite(feedthrough, tmp_path / "fb.fmu", units={IN: "rpm"}, defs=("rpm",))
    # "ft" only in the system structure's own units
    ssd_units = ('<ssd:Units><ssc:Unit name="ft"><ssc:BaseUnit m="1" factor="0.3048"/>'
                 "</ssc:Unit></ssd:Units>\n")  # fmt: skip
    params = f'<ssv:Parameter name="{IN}"><ssv:Real value="10" unit="ft"/></ssv:Parameter>'
    conn = (f'<ssd:Connection startElement="a" startConnector="{OUT}" endElement="b" '
            f'endConnector="{IN}"><ssc:LinearTransformation factor="2"/></ssd:Connection>')
    path = _ssp(tmp_path / "c.ssp", {"a": a, "b": b}, conn, _ssv(params), ssd_units)
    sc = load_scenario(path)
    assert sc.component("a").parameters[IN] == pytest.approx(3.048, rel=1e-15)
    sc = dataclasses.replace(sc, record=(("b", OUT),))
    resolved, rec = run(sc)
    assert rec.column(f"b.{OUT}")[-1] == pytest.approx(2 * 3.048 / RPM, rel=1e-14)
    assert resolved.connections[0].given == (2.0, 0.0)


def test_connection_defaults_are_unchanged():
    c = Connection("a", "y", "b", "u")
    assert (c.suppress_unit_conversion, c.units, c.given, c.written) == (False, None, None,
                                                                         (1.0, 0.0))  # fmt: skip


def rewrite3(fmu: Path, out: Path, units: dict, defs) -> Path:
    """``rewrite`` for an FMI 3.0 FMU (its ``UnitDefinitions`` exist already)."""
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                for var, unit in units.items():
                    head = f'name="{var}"'
                    j = text.index(head) + len(head)
                    text = text[:j] + f" unit={quoteattr(unit)}" + text[j:]
                j = text.index("<UnitDefinitions>") + len("<UnitDefinitions>")
                text = text[:j] + "".join(_unit_xml(n) for n in defs) + text[j:]
                data = text.encode()
            zout.writestr(item, data)
    return out


def test_fmi3_units_are_converted(tmp_path):
    fmu = build_test_fmu("feedthrough", 3, tmp_path / "fmi3", ("cs",))
    a = rewrite3(fmu, tmp_path / "a.fmu", {OUT: "rad/s"}, ("rad/s", "rpm"))
    b = rewrite3(fmu, tmp_path / "b.fmu", {IN: "rpm"}, ("rad/s", "rpm"))
    comps = {"a": (a, {IN: 10.0}), "b": (b, {})}
    resolved, rec = run(scenario(tmp_path, comps, [f'"a.{OUT} -> b.{IN}"'], [f'"b.{OUT}"']))
    assert resolved.connections[0].units == ("rad/s", "rpm")
    assert rec.column(f"b.{OUT}")[-1] == pytest.approx(10.0 / RPM, rel=1e-14)


def test_names_zenoh_reserves_are_published_percent_encoded(feedthrough, tmp_path):
    """``* $ ? # / % @`` and white space are zenoh's: a signal's key chunk writes them %XX."""
    import threading

    from conftest import wait_for

    from cosim import scenario as build
    from cosim.bus import decode_samples
    from cosim.run import RunSession

    a = rewrite(feedthrough, tmp_path / "a.fmu", rename={OUT: "x*/#$? %@"})
    sc = build("keys", {"a": {"fmu": str(a), "parameters": {IN: 1.5}}},
               record=["a.'x*/#$? %@'"], step=0.1, stop_time=0.2)  # fmt: skip
    got, lock = {}, threading.Lock()

    def on(sample):
        with lock:
            got[str(sample.key_expr)] = decode_samples(sample.payload)[-1]  # a batch's last

    key = "cosim/names-run/a/x%2A%2F%23%24%3F%20%25%40"
    with RunSession(sc) as s:
        sub = s.bus().declare_subscriber("cosim/names-run/a/*", on)
        assert s.run(publish_every=1, run_id="names-run").ok
        wait_for(lambda: key in got and got[key][0] == 0.2, timeout=30, what=f"a sample on {key}")
        sub.undeclare()
    assert got[key] == (0.2, 1.5) and list(got) == [key]
