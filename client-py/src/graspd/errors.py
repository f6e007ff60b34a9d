"""Errors the client raises: one exception type carrying the gRPC status code and message."""

from __future__ import annotations

import grpc


class GraspdError(Exception):
    """A call to graspd failed; ``code`` is the gRPC status, ``details`` the server's message."""

    def __init__(self, method: str, code: grpc.StatusCode, details: str) -> None:
        super().__init__(f"{method}: {code.name}: {details}")
        self.method = method
        self.code = code
        self.details = details

    @classmethod
    def from_rpc_error(cls, method: str, error: grpc.RpcError) -> GraspdError:
        code = error.code() if hasattr(error, "code") else grpc.StatusCode.UNKNOWN
        details = error.details() if hasattr(error, "details") else str(error)
        return cls(method, code, details or "")
