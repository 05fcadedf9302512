"""The method presets are declared once (mecanum_twin.blocks.methods.PRESETS): every table that names methods is
derived from it, and a run's method label is one answer wherever it is asked."""
from mecanum_twin.cli import main as cli
from mecanum_twin.blocks import methods
from mecanum_twin.studies.reproduction import claims, figures
from mecanum_twin.studies.reproduction.cases import MATRIX_METHODS
from mecanum_twin.sim.scenario import METHODS, TOP_OPTIONS, load_scenario
from mecanum_twin.sim.simulate import simulate


def test_every_table_of_methods_is_the_presets():
    names = set(methods.PRESETS)
    assert set(methods.METHODS) == names and set(TOP_OPTIONS["method"].choices) == names
    # the reproduction matrix (and the studies' "all methods") runs the paper's methods, the voltage-drive presets
    assert set(MATRIX_METHODS) == set(METHODS) == set(methods.PAPER_METHODS) == {
        n for n, p in methods.PRESETS.items() if p.drive == "voltage"}
    # the figures draw only methods they have a colour for: a preset missing there would silently vanish
    assert set(figures.COLORS) == names and set(figures.LABELS) == names and set(claims.SHORT) == names
    for name, p in methods.PRESETS.items():
        assert methods.METHODS[name] == (p.controller, p.observer)
        assert figures.LABELS[name] == claims.SHORT[name] == methods.display_name(name) == p.label


def test_method_label_is_one_answer(tmp_path):
    # a file that picks the RSTSM-HOSMO preset but swaps its observer for the HGO runs RSTSM-HGO's blocks
    sc = load_scenario("circle", ["duration=0.01", 'method="rstsm-hosmo"', 'observer.kind="hgo"'])
    assert cli.method_label(sc) == simulate(sc).method == "rstsm-hgo"
    other = load_scenario("circle", ["duration=0.01", 'method="stsm-hosmo"', 'observer.kind="hgo"'])
    assert cli.method_label(other) == simulate(other).method == "stsm+hgo"
    assert methods.display_name("stsm+hgo") == "stsm+hgo"
