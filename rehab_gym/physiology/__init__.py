"""Physiology: EMG processing (and, later, the patient model)."""

from __future__ import annotations

from rehab_gym.physiology.emg_filter import (
    DEFAULT_TS_SAMPLES,
    StreamingKernelFilter,
    alpha_kernel,
    emg_norm,
    initial_state,
    kernel_dc_gain,
    kernel_filter_direct,
    kernel_filter_streaming,
    kernel_length,
)

__all__ = [
    "DEFAULT_TS_SAMPLES",
    "StreamingKernelFilter",
    "alpha_kernel",
    "emg_norm",
    "initial_state",
    "kernel_dc_gain",
    "kernel_filter_direct",
    "kernel_filter_streaming",
    "kernel_length",
]
