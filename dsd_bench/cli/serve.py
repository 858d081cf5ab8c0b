"""``dsd-bench serve``: serve a policy over a websocket in openpi's protocol (see :mod:`dsd_bench.serving.serve`), or
with ``--protocol vla-eval`` in vla-eval's (:mod:`dsd_bench.interop.vla_eval_server`: the bridge, which also serves
a ``ws://`` policy of another ``dsd-bench serve`` to vla-eval's runner)."""

from __future__ import annotations

import sys


def _is_loopback(host: str) -> bool:
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _serve_vla_eval(args) -> int:
    from dsd_bench.cli.common import restore_ctrl_c
    from dsd_bench.errors import UsageError
    from dsd_bench.harness.extras import require

    given = [flag for flag, on in (("--api-key", args.api_key is not None), ("--max-batch", args.max_batch != 16),
                                   ("--max-wait-ms", args.max_wait_ms != 2.0)) if on]
    if given:
        raise UsageError(f"--protocol vla-eval: {', '.join(given)} do not apply (vla-eval's protocol has no API key "
                         "and this bridge answers one observation at a time); expected them only with --protocol "
                         "openpi")
    require("vla_eval", "vla-eval", "dsd-bench serve --protocol vla-eval")
    from dsd_bench.interop.vla_eval_server import DSDBenchModelServer, serve

    server = DSDBenchModelServer(args.policy, args.suite, codec=args.codec, decode=args.decode,
                                 temperature=args.temperature)

    def ready(port):
        print(f"serving {args.policy!r} (suite {server.suite}) to vla-eval at ws://{args.host}:{port} (vla-eval's "
              "model-server protocol); Ctrl-C stops", flush=True)

    restore_ctrl_c()
    serve(server, args.host, args.port, on_ready=ready)
    return 0


def _cmd_serve(args) -> int:
    import os

    from dsd_bench.cli.common import debug_requested, restore_ctrl_c

    if args.protocol == "vla-eval":
        return _serve_vla_eval(args)
    from dsd_bench.serving.remote import API_KEY_ENV
    from dsd_bench.serving.serve import PolicyServer

    key = args.api_key if args.api_key is not None else (os.environ.get(API_KEY_ENV) or None)
    server = PolicyServer(args.policy, args.suite, codec=args.codec, decode=args.decode, temperature=args.temperature,
                          host=args.host, port=args.port, api_key=key, max_batch=args.max_batch,
                          max_wait_ms=args.max_wait_ms, max_message_bytes=int(args.max_message_mb * 2 ** 20))

    def ready(s):   # the warning comes once the socket listens: a server that cannot listen only says why
        if key is None and not _is_loopback(args.host):
            print(f"warning: serving on {args.host} without an API key: anyone who reaches this port can call the "
                  f"policy (set --api-key or ${API_KEY_ENV})", file=sys.stderr)
        batching = (f"batched (up to {s.max_batch} requests within {s.max_wait_ms:g} ms)" if s.batched
                    else "one request at a time per connection")
        print(f"serving {s.spec!r} ({s.metadata['policy_name']}, suite {s.suite.name}) at {s.url}, {batching}"
              f"{', API key required' if key else ''}; Ctrl-C stops", flush=True)

    if debug_requested(args):   # a policy's traceback on a request that raised (else one line per request)
        import logging

        serve_log = logging.getLogger("dsd_bench.serve")
        serve_log.setLevel(logging.DEBUG)
        serve_log.addHandler(logging.StreamHandler())
    restore_ctrl_c()   # a server started in the background of a shell inherits an ignored SIGINT
    server.serve_forever(on_ready=ready)
    return 0


def add_parser(subparsers) -> None:
    from dsd_bench.harness.policies import BUILTIN_POLICIES
    from dsd_bench.serving.serve import DEFAULT_MAX_MESSAGE_BYTES, DEFAULT_PORT
    from dsd_bench.suites.suite import SUITES
    from dsd_bench.tokenizers.decoding import DECODINGS

    p = subparsers.add_parser(
        "serve", help="serve a policy over a websocket (openpi's WebsocketClientPolicy protocol)",
        description="Serve POLICY for SUITE over a websocket with msgpack-encoded numpy arrays, in the protocol of "
                    "openpi's WebsocketClientPolicy: metadata on connect, one observation per request, "
                    "{'actions': (k, D) raw actions} per reply. `dsd-bench run --policy ws://HOST:PORT` plays "
                    "episodes against it. Requests of many clients to the reference VLA are batched. With "
                    "--protocol vla-eval it speaks vla-eval's model-server protocol instead (vla-eval run --config "
                    "examples/vla-eval/SUITE.yaml plays against it), and POLICY may be ws://HOST:PORT, a policy "
                    "another `dsd-bench serve` serves: the bridge between the two protocols.")
    p.add_argument("--policy", required=True,
                   help=f"one of {list(BUILTIN_POLICIES)}, a checkpoint directory, or module:factory (with --protocol "
                        "vla-eval also ws://HOST:PORT)")
    p.add_argument("--protocol", default="openpi", choices=("openpi", "vla-eval"),
                   help="openpi (default: openpi-client's WebsocketClientPolicy, `dsd-bench run --policy ws://...`) "
                        "or vla-eval (its runner's model-server protocol; needs dsd-bench[vla-eval])")
    p.add_argument("--suite", default="lighttrack", help=f"suite name: one of {sorted(SUITES)} (default lighttrack)")
    p.add_argument("--codec", default=None, help="codec name (BIN, DSD-BIN, ...) for token-emitting policies")
    p.add_argument("--decode", default=DECODINGS[0], choices=DECODINGS,
                   help="how a token policy reads tokens from its distributions (as `dsd-bench run --decode`)")
    p.add_argument("--temperature", type=float, default=1.0, help="softmax temperature (as `dsd-bench run`)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: this machine only; 0.0.0.0 for every interface)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"port (default {DEFAULT_PORT}; 0: a free one)")
    p.add_argument("--api-key", default=None,
                   help="refuse connections without the header 'Authorization: Api-Key KEY' (default: "
                        "$DSD_BENCH_API_KEY if set, else no key)")
    p.add_argument("--max-batch", type=int, default=16,
                   help="most requests in one batched forward pass of the reference VLA (1: no batching; default 16)")
    p.add_argument("--max-wait-ms", type=float, default=2.0,
                   help="how long a batch waits for more requests after its first (default 2 ms)")
    p.add_argument("--max-message-mb", type=float, default=DEFAULT_MAX_MESSAGE_BYTES / 2 ** 20,
                   help=f"largest request accepted, in MiB (default {DEFAULT_MAX_MESSAGE_BYTES // 2 ** 20}); a larger "
                        "one closes its connection")
    p.set_defaults(func=_cmd_serve, interrupted="server stopped")
