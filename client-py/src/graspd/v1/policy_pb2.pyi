from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class ModelKind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    MODEL_KIND_UNSPECIFIED: _ClassVar[ModelKind]
    MODEL_KIND_GRASP_QUALITY: _ClassVar[ModelKind]
    MODEL_KIND_POLICY: _ClassVar[ModelKind]
MODEL_KIND_UNSPECIFIED: ModelKind
MODEL_KIND_GRASP_QUALITY: ModelKind
MODEL_KIND_POLICY: ModelKind

class StepPolicyRequest(_message.Message):
    __slots__ = ("model", "observations", "batch_size")
    MODEL_FIELD_NUMBER: _ClassVar[int]
    OBSERVATIONS_FIELD_NUMBER: _ClassVar[int]
    BATCH_SIZE_FIELD_NUMBER: _ClassVar[int]
    model: str
    observations: _containers.RepeatedScalarFieldContainer[float]
    batch_size: int
    def __init__(self, model: _Optional[str] = ..., observations: _Optional[_Iterable[float]] = ..., batch_size: _Optional[int] = ...) -> None: ...

class StepPolicyResponse(_message.Message):
    __slots__ = ("actions", "batch_size", "action_dim", "inference_us")
    ACTIONS_FIELD_NUMBER: _ClassVar[int]
    BATCH_SIZE_FIELD_NUMBER: _ClassVar[int]
    ACTION_DIM_FIELD_NUMBER: _ClassVar[int]
    INFERENCE_US_FIELD_NUMBER: _ClassVar[int]
    actions: _containers.RepeatedScalarFieldContainer[float]
    batch_size: int
    action_dim: int
    inference_us: int
    def __init__(self, actions: _Optional[_Iterable[float]] = ..., batch_size: _Optional[int] = ..., action_dim: _Optional[int] = ..., inference_us: _Optional[int] = ...) -> None: ...

class PolicyStreamRequest(_message.Message):
    __slots__ = ("model", "sequence", "observation")
    MODEL_FIELD_NUMBER: _ClassVar[int]
    SEQUENCE_FIELD_NUMBER: _ClassVar[int]
    OBSERVATION_FIELD_NUMBER: _ClassVar[int]
    model: str
    sequence: int
    observation: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, model: _Optional[str] = ..., sequence: _Optional[int] = ..., observation: _Optional[_Iterable[float]] = ...) -> None: ...

class PolicyStreamResponse(_message.Message):
    __slots__ = ("sequence", "action", "inference_us")
    SEQUENCE_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    INFERENCE_US_FIELD_NUMBER: _ClassVar[int]
    sequence: int
    action: _containers.RepeatedScalarFieldContainer[float]
    inference_us: int
    def __init__(self, sequence: _Optional[int] = ..., action: _Optional[_Iterable[float]] = ..., inference_us: _Optional[int] = ...) -> None: ...

class ModelInfo(_message.Message):
    __slots__ = ("name", "kind", "input_dim", "output_dim", "action_low", "action_high", "device", "manifest", "feature_spec", "is_default")
    NAME_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    INPUT_DIM_FIELD_NUMBER: _ClassVar[int]
    OUTPUT_DIM_FIELD_NUMBER: _ClassVar[int]
    ACTION_LOW_FIELD_NUMBER: _ClassVar[int]
    ACTION_HIGH_FIELD_NUMBER: _ClassVar[int]
    DEVICE_FIELD_NUMBER: _ClassVar[int]
    MANIFEST_FIELD_NUMBER: _ClassVar[int]
    FEATURE_SPEC_FIELD_NUMBER: _ClassVar[int]
    IS_DEFAULT_FIELD_NUMBER: _ClassVar[int]
    name: str
    kind: ModelKind
    input_dim: int
    output_dim: int
    action_low: _containers.RepeatedScalarFieldContainer[float]
    action_high: _containers.RepeatedScalarFieldContainer[float]
    device: str
    manifest: str
    feature_spec: str
    is_default: bool
    def __init__(self, name: _Optional[str] = ..., kind: _Optional[_Union[ModelKind, str]] = ..., input_dim: _Optional[int] = ..., output_dim: _Optional[int] = ..., action_low: _Optional[_Iterable[float]] = ..., action_high: _Optional[_Iterable[float]] = ..., device: _Optional[str] = ..., manifest: _Optional[str] = ..., feature_spec: _Optional[str] = ..., is_default: _Optional[bool] = ...) -> None: ...

class RefusedModel(_message.Message):
    __slots__ = ("path", "reason")
    PATH_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    path: str
    reason: str
    def __init__(self, path: _Optional[str] = ..., reason: _Optional[str] = ...) -> None: ...

class ListModelsRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class ListModelsResponse(_message.Message):
    __slots__ = ("models", "refused")
    MODELS_FIELD_NUMBER: _ClassVar[int]
    REFUSED_FIELD_NUMBER: _ClassVar[int]
    models: _containers.RepeatedCompositeFieldContainer[ModelInfo]
    refused: _containers.RepeatedCompositeFieldContainer[RefusedModel]
    def __init__(self, models: _Optional[_Iterable[_Union[ModelInfo, _Mapping]]] = ..., refused: _Optional[_Iterable[_Union[RefusedModel, _Mapping]]] = ...) -> None: ...
