"""The machine record written into summary.json and codesign.json, and its one-line form."""

import os

import warp as wp

from warpworm.host import PACKAGES, describe_host, host_words


def test_the_record_names_the_gpu_only_for_a_cuda_device(device):
    host = describe_host(device)
    assert host["cpu_cores"] == (os.cpu_count() or 1) and host["packages"]["warp-lang"] == wp.config.version
    assert set(host["packages"]) == set(PACKAGES)
    if device.startswith("cuda"):
        assert host["gpu"] == wp.get_device(device).name and host["gpu"]
        assert host_words(host).startswith(f"{host['gpu']}; ")
    else:
        assert "gpu" not in host and not host_words(host).startswith(";")


def test_one_line_puts_the_gpu_first_and_leaves_out_missing_packages():
    host = dict(
        machine="x86_64 Linux",
        cpu="AMD EPYC 7B13",
        cpu_cores=16,
        python="3.12.3",
        packages={
            "warp-lang": "1.20.1",
            "torch": "2.9.0",
            "numpy": "2.3.0",
            "stable-baselines3": None,
            "gymnasium": "1.4.0",
        },
        gpu="NVIDIA H100 80GB HBM3",
    )
    assert host_words(host) == (
        "NVIDIA H100 80GB HBM3; AMD EPYC 7B13, 16 CPU cores (x86_64 Linux); Python 3.12.3; "
        "warp-lang 1.20.1, torch 2.9.0, numpy 2.3.0, gymnasium 1.4.0"
    )
    assert host_words({**host, "cpu": ""}).startswith("NVIDIA H100 80GB HBM3; unknown CPU, 16 CPU cores")
