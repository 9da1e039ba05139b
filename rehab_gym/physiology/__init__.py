"""Physiology: the patient's arm, muscles, motor control, EMG armband and the paper's EMG filter."""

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
