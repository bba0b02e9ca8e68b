"""`rootscope simulate` through the CLI."""

from rootscope.cli import main


def test_unknown_species_exit_2_with_valid_list(tmp_path, capsys):
    rc = main(["simulate", "--species", "mango", "--out", str(tmp_path / "o"), "--quiet"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "mango" in err and "daucus_carota" in err and "crypsis_aculeata" in err
    assert not (tmp_path / "o").exists()


def test_unknown_condition_exit_2(tmp_path, capsys):
    rc = main(["simulate", "--conditions", "control,salt", "--out", str(tmp_path / "o"), "--quiet"])
    assert rc == 2
    assert "drought" in capsys.readouterr().err


def test_needs_out(capsys):
    assert main(["simulate"]) == 2
    assert "--out" in capsys.readouterr().err


def test_unwritable_out_exit_2(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("")
    assert main(["simulate", "--out", str(f / "sub"), "--quiet"]) == 2


def test_simulate_and_describe(tmp_path, capsys):
    out = tmp_path / "d"
    rc = main(
        [
            "simulate",
            "--preset",
            "small",
            "--species",
            "medicago_truncatula",
            "--conditions",
            "control",
            "--n-per-cell",
            "2",
            "--seed",
            "9",
            "--workers",
            "2",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    captured = capsys.readouterr()
    assert "2 plants made" in captured.out
    assert "simulate" in captured.err  # the tqdm bar
    assert (out / "manifest.csv").is_file()
    assert main(["simulate", "--describe", str(out)]) == 0
    md = capsys.readouterr().out
    assert "*Medicago truncatula*" in md and "| species |" in md
    # describing a folder that is not a data set is a clean error
    assert main(["simulate", "--describe", str(tmp_path)]) == 2
