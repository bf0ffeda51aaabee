"""``hexbug modes``: the mode table on screen, as CSV, and the mode-shape figure."""

import numpy as np
import pandas as pd

from hexbug_tracking.lattice import ladder_mode_closed_form
from modelfit.cli import main


def test_modes_prints_and_writes_the_closed_form_table(tmp_path, capsys):
    assert main(["modes", "--width", "2", "--length", "12", "-o", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "0.012713" in printed and "transverse" in printed
    table = pd.read_csv(tmp_path / "modes.csv")
    assert list(table.columns) == ["index", "omega2", "kind", "harmonic", "branch"]
    transverse, longitudinal = ladder_mode_closed_form(2, 12, 1.28)
    np.testing.assert_allclose(table["omega2"], np.sort(np.r_[transverse, longitudinal]), atol=1e-9)
    assert table.loc[0, "kind"] == "transverse" and table.loc[0, "harmonic"] == 1
    assert (tmp_path / "modes.png").stat().st_size > 10_000


def test_modes_without_prestress_says_so(capsys):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["modes", "--width", "2", "--length", "5", "--prestretch", "1"]) == 0
    assert "5 zero (floppy) modes" in capsys.readouterr().out


def test_modes_bad_parameter_is_one_line_exit_2(capsys):
    assert main(["modes", "--width", "0", "--length", "5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "width >= 1" in err
