"""Serving a policy over a websocket and calling a served one: ``dsd-bench serve`` and ``--policy ws://...``.

* :mod:`~dsd_bench.serving.serve`: the server (openpi's policy protocol: metadata, then one chunk per observation);
* :mod:`~dsd_bench.serving.remote`: :class:`~dsd_bench.serving.remote.RemotePolicy`, the harness's client;
* :mod:`~dsd_bench.serving.wire`: the msgpack encoding of numpy arrays both ends use.

Needs ``pip install 'dsd-bench[serve]'`` (websockets, msgpack), imported only when used.
"""
