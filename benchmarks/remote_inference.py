"""What the served path costs per step with the depth map packed, against RGB alone, on LeRobot 0.7's transport.

    python benchmarks/remote_inference.py [--steps 200] --output benchmarks/results/remote_inference.txt

Per observation, at 64x64 and 480x640: the bytes of the observation message as LeRobot's remote inference codec
encodes it (``raw`` images), and the round trip over Zenoh on loopback between two processes, as a robot and a
server exchange one step: the client encodes the observation and sends it; the server decodes it, converts each
image as LeRobot's ``PolicyRunner`` does (CHW float / 255), unpacks the depth map with the checkpoint's step
(``vgdp_unpack_depth``) and answers with an 8 x 8 float32 action chunk, which the client decodes. No policy runs:
its compute is the same whichever form the depth arrives in. The ratios compare packed depth with RGB alone
(state + RGB image), both measured in this run, step by step in turn.
"""

import argparse
import multiprocessing
import statistics
import time
from pathlib import Path

import numpy as np
import torch
from lerobot.remote_inference.codec import RGBImage, decode_message, encode_message
from lerobot.transport import Envelope, MessageType, ZenohConfig, ZenohTransport

from lerobot_vgdp.geometry.packed_depth import UnpackDepthStep, pack_depth, packed_depth_key
from lerobot_vgdp.study.provenance import hardware, project_commit

KEY = "benchmark/remote_inference/step"
RGB, DEPTH = "observation.images.front", "observation.images.front_depth"
PACKED = packed_depth_key(DEPTH)
SIZES = ((64, 64), (480, 640))
FORMS = ("rgb only", "rgb + packed depth")
IDS = {"instance_id": "instance", "session_id": "session"}


def observation(height: int, width: int, with_depth: bool, rng: np.random.Generator) -> Envelope:
    features = {"observation.state": rng.standard_normal(8).astype(np.float32),
                RGB: RGBImage(rng.integers(0, 256, (height, width, 3), dtype=np.uint8))}
    if with_depth:
        depth = rng.integers(300, 3000, (height, width), dtype=np.uint16) * (rng.random((height, width)) > 0.05)
        features[PACKED] = RGBImage(pack_depth(depth.astype(np.uint16)))
    return Envelope(MessageType.OBSERVATION, request_id=f"r{rng.integers(1 << 30)}", body={"features": features},
                    **IDS)


def serve(endpoint: str, ready) -> None:
    """The server side of one step, until the process is terminated."""
    torch.set_num_threads(1)
    transport = ZenohTransport(ZenohConfig(listen_endpoints=[endpoint])).open()
    queries = transport.declare_queryable(KEY, capacity=4)
    unpack = UnpackDepthStep(depth_key=DEPTH)
    ready.set()
    while True:
        query = queries.get(timeout=None)
        message = decode_message(query.payload)
        batch = {name: torch.from_numpy(np.array(value)).permute(2, 0, 1).float().div_(255)[None]
                 for name, value in message.body["features"].items() if name != "observation.state"}
        unpack.observation(batch)
        chunk = np.zeros((8, 8), np.float32)
        query.reply(encode_message(message.reply(MessageType.ACTION, {"canonical_actions": chunk})))


def round_trips_ms(transport: ZenohTransport, messages: list[Envelope]) -> list[float]:
    times = []
    for message in messages:
        start = time.perf_counter()
        (reply,) = transport.query(KEY, encode_message(message), timeout=10.0, congestion_control="block")
        decode_message(reply)
        times.append((time.perf_counter() - start) * 1e3)
    return times


def measure(steps: int, endpoint: str) -> dict[tuple, tuple[int, list[float]]]:
    context = multiprocessing.get_context("spawn")
    ready = context.Event()
    server = context.Process(target=serve, args=(endpoint, ready), daemon=True)
    server.start()
    try:
        if not ready.wait(120):
            raise RuntimeError("the benchmark's server process did not start")
        transport = ZenohTransport(ZenohConfig(connect_endpoints=[endpoint])).open()
        rng = np.random.default_rng(0)
        results = {}
        for height, width in SIZES:
            messages = {form: [observation(height, width, form != FORMS[0], rng) for _ in range(8)] for form in FORMS}
            timed = {form: [] for form in FORMS}
            for step in range(steps + 24):  # the forms alternate, so a change of the machine's load hits both alike
                for form in FORMS:
                    times = round_trips_ms(transport, [messages[form][step % 8]])
                    if step >= 24:  # the first rounds warm up routes and allocations
                        timed[form] += times
            for form in FORMS:
                results[(height, width, form)] = (len(encode_message(messages[form][0])), timed[form])
        transport.close()
        return results
    finally:
        server.terminate()
        server.join()


def unpacking_ms(height: int, width: int, steps: int) -> float:
    """The server's unpacking step alone (median), on the tensor LeRobot's runner hands it."""
    depth = np.random.default_rng(1).integers(300, 3000, (height, width), dtype=np.uint16)
    packed = torch.from_numpy(pack_depth(depth)).permute(2, 0, 1).float().div_(255)[None]
    step, times = UnpackDepthStep(depth_key=DEPTH), []
    for _ in range(steps):
        start = time.perf_counter()
        step.observation({PACKED: packed})
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def report(results: dict[tuple, tuple[int, list[float]]], steps: int) -> str:
    lines = [f"# {project_commit()} on {hardware(1)}",
             f"LeRobot remote inference transport, one step over Zenoh on loopback, {steps} steps per row "
             "(bytes: the observation message; round trip: encode, send, server decode + image conversion + "
             "unpacking, an 8x8 action reply, decode; no policy)"]
    for height, width in SIZES:
        base_bytes, base_times = results[(height, width, FORMS[0])]
        for form in FORMS:
            size, times = results[(height, width, form)]
            median = statistics.median(times)
            p90 = statistics.quantiles(times, n=10)[-1]
            lines.append(f"{f'{height}x{width}':<8} {form:<19} {size:>10,} bytes  round trip median {median:7.2f} ms "
                         f"(p90 {p90:7.2f})   ratio vs rgb only: bytes {size / base_bytes:.2f}x, "
                         f"latency {median / statistics.median(base_times):.2f}x")
        lines.append(f"{f'{height}x{width}':<8} of which the unpacking step alone: median "
                     f"{unpacking_ms(height, width, steps):.2f} ms")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--endpoint", default="tcp/127.0.0.1:17448", help="loopback endpoint of the server process")
    parser.add_argument("--output", type=Path, help="also write the report here")
    args = parser.parse_args()
    text = report(measure(args.steps, args.endpoint), args.steps)
    print(text, end="")
    if args.output:
        args.output.write_text(text)


if __name__ == "__main__":
    main()
