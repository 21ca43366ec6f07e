# {{ v.provenance }}
#
# Build flags for {{ v.prefix }}.c ({{ v.real }}): the ones `gearforge verify` builds it with (f64 bit
# for bit against the reference controller, f32 within its rounding bounds, and on a target
# bit for bit against the host). Include this file from a Makefile and compile
# $({{ v.upper }}_SOURCES) with $({{ v.upper }}_CFLAGS) added to the target's own flags:
#   -std=c99           the language of the generated code
#   -ffp-contract=off  no fused multiply-add: a * b + c rounds twice, as verified (GCC fuses
#                      by default outside the ISO modes, clang within a statement, and on a
#                      Cortex-M4F a fused vfma.f32 changes the result's last bits)
# `gearforge verify MODEL --target cortex-m4f` cross-compiles and replays it on an emulated
# Cortex-M4F with these flags and the core's own (-mcpu=cortex-m4 -mthumb -mfloat-abi=hard
# -mfpu=fpv4-sp-d16 -O2).
{{ v.upper }}_SOURCES := {{ v.prefix }}.c
{{ v.upper }}_CFLAGS := -std=c99 -ffp-contract=off
{%- if v.needs_math %}
{{ v.upper }}_LDLIBS := -lm
{%- endif %}
