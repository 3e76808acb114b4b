"""dist/Vehicle4WD.dbc, written from the mapping table (mapping.py): one BO_ per frame with its
CRC and alive-counter signals first, the signals with their scaling, range, unit and receiver,
value tables for the gears, comments (the E2E algorithm, each frame and signal) and the
attributes GenMsgCycleTime and GenMsgSendType (Cyclic) that CAN tools read, plus E2E_DataID
and E2E_TimeoutTime (ms) of this project."""
from pathlib import Path

from . import can_mapping as mapping, e2e_profile

CRC_SUFFIX, COUNTER_SUFFIX = "_CRC", "_AliveCounter"
E2E_COMMENT = ("End-to-end protection: AUTOSAR E2E profile 1 (E2E_P01), data-ID mode BOTH: byte 0 is the "
               "CRC-8 SAE J1850 (polynomial 0x1D, start value 0x00, no final XOR, as E2E_P01 computes it) over "
               "the frame's E2E_DataID (low byte, then high byte) and bytes 1..7; the low nibble of byte 1 the "
               "alive counter 0..14 incremented per frame. A receiver runs E2E_P01Check (MaxDeltaCounterInit "
               f"{e2e_profile.MAX_DELTA_COUNTER_INIT}) and the E2E state machine (window {e2e_profile.WINDOW_SIZE} "
               "checks): it uses a frame whose status is OK while the state machine is VALID; after "
               f"{mapping.TIMEOUT_CYCLES} cycle times without one (E2E_TimeoutTime) the frame is timed out. "
               "Generated from the Vehicle4WD CAN mapping table: do not edit.")


def _num(x):
    return f"{x:.12g}"


def _quote(text):
    return text.replace('"', "'")


def _signal_line(name, start, length, signed, factor, lo, hi, unit, receiver):
    return (f' SG_ {name} : {start}|{length}@1{"-" if signed else "+"} ({_num(factor)},0) '
            f'[{_num(lo)}|{_num(hi)}] "{unit}" {receiver}')


def dbc_text(frames=mapping.FRAMES):
    lines = ['VERSION ""', "", "", "NS_ :", "\tCM_", "\tBA_DEF_", "\tBA_", "\tVAL_", "\tBA_DEF_DEF_", "",
             "BS_:", "", f"BU_: {mapping.PLANT_NODE} {mapping.ECU_NODE}", "", ""]
    comments, values = [f'CM_ "{_quote(E2E_COMMENT)}";'], []
    for f in frames:
        lines.append(f"BO_ {f.frame_id} {f.name}: {mapping.DLC} {f.sender}")
        lines.append(_signal_line(f.name + CRC_SUFFIX, 0, 8, False, 1, 0, 255, "", f.receiver))
        lines.append(_signal_line(f.name + COUNTER_SUFFIX, mapping.COUNTER_START_BIT, mapping.COUNTER_BITS, False,
                                  1, 0, mapping.COUNTER_MODULO - 1, "", f.receiver))
        comments.append(f'CM_ BO_ {f.frame_id} "{_quote(f.comment)}";')
        comments.append(f'CM_ SG_ {f.frame_id} {f.name + CRC_SUFFIX} "CRC-8 SAE J1850 over data ID and bytes 1..7";')
        comments.append(f'CM_ SG_ {f.frame_id} {f.name + COUNTER_SUFFIX} "Alive counter 0..14";')
        for s in f.signals:
            lines.append(_signal_line(s.name, s.start, s.length, s.signed, s.factor, s.minimum, s.maximum,
                                      s.unit or "", f.receiver))
            comments.append(f'CM_ SG_ {f.frame_id} {s.name} "{_quote(s.description)}";')
            if s.choices:
                pairs = " ".join(f'{k} "{v}"' for k, v in sorted(s.choices.items()))
                values.append(f"VAL_ {f.frame_id} {s.name} {pairs} ;")
        lines.append("")
    lines += ["", *comments,
              'BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;',
              'BA_DEF_ BO_ "GenMsgSendType" ENUM "Cyclic","NoMsgSendType";',
              'BA_DEF_ BO_ "E2E_DataID" INT 0 65535;',
              'BA_DEF_ BO_ "E2E_TimeoutTime" INT 0 65535;',
              'BA_DEF_ "BusType" STRING ;',
              'BA_DEF_DEF_ "GenMsgCycleTime" 0;',
              'BA_DEF_DEF_ "GenMsgSendType" "NoMsgSendType";',
              'BA_DEF_DEF_ "E2E_DataID" 0;',
              'BA_DEF_DEF_ "E2E_TimeoutTime" 0;',
              'BA_DEF_DEF_ "BusType" "CAN";',
              'BA_ "BusType" "CAN";']
    for f in frames:
        lines += [f'BA_ "GenMsgCycleTime" BO_ {f.frame_id} {f.cycle_ms};',
                  f'BA_ "GenMsgSendType" BO_ {f.frame_id} 0;',
                  f'BA_ "E2E_DataID" BO_ {f.frame_id} {f.data_id};',
                  f'BA_ "E2E_TimeoutTime" BO_ {f.frame_id} {f.timeout_ms};']
    lines += values
    return "\n".join(lines) + "\n"


def write_dbc(dest):
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_text(dbc_text())
    return dest
