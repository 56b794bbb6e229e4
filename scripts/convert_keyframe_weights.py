"""Convert a keyframe network written by torch (``paak train`` before issue 27: a ``.pt``) to the ``.npz`` that
``paak.keyframes.network.load_network`` reads without torch.

Run: .venv/bin/python scripts/convert_keyframe_weights.py IN.pt OUT.npz
(The shipped paak/resources/keyframes/keyframe_net.npz was made this way from the former keyframe_net.pt.)
"""

from __future__ import annotations

import argparse

import torch

from paak.keyframes.network import NetworkConfig, parameter_names, save_network


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source")
    parser.add_argument("target")
    args = parser.parse_args()
    state = torch.load(args.source, map_location="cpu", weights_only=True)
    parameters = {name: state["state_dict"][name].numpy() for name in parameter_names()}
    save_network(NetworkConfig(**state["config"]), parameters, args.target, state["meta"])
    print(f"{args.source} -> {args.target}")


if __name__ == "__main__":
    main()
