"""Protobuf and gRPC stubs of ``graspd.v1``, generated from ``proto/`` by ``make proto``."""
