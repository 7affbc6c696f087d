"""``polycheck batch``: many saved check requests checked on one machine or on a Ray cluster.

Top-down: :mod:`.cli` (the command) → :mod:`.engines` (local or Ray: who runs which shard) →
:mod:`.shards` (inputs split into shards, one shard run and written atomically, resumable) →
:mod:`.core` (the pure function: a batch of request bodies → verdict rows and error records, through the
service's own decoding, validation and conversion, :func:`polycheck_server.service.check`).

Installed as ``polycheck_batch``; needs the ``batch`` extra (the ``ray`` extra for ``--engine ray``).
"""
