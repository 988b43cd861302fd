from conftest import run_snowkey


def test_version():
    out = run_snowkey("--version")
    assert out.stdout.startswith("snowkey ")
