// The entry and exit of the hand-written ISRs that work in r24, r25 and Z (uart.cpp's RX ISR,
// twi_bus.cpp's TWI ISR): string pieces of their inline assembly, SREG kept in r24's slot.
#ifndef TSA_FW_ISR_ASM_H
#define TSA_FW_ISR_ASM_H

#define FW_ISR_SAVE_R24_R25_Z \
    "push r24\n\t"            \
    "in r24, __SREG__\n\t"    \
    "push r24\n\t"            \
    "push r25\n\t"            \
    "push r30\n\t"            \
    "push r31\n\t"

#define FW_ISR_RESTORE_R24_R25_Z_RETI \
    "pop r31\n\t"                     \
    "pop r30\n\t"                     \
    "pop r25\n\t"                     \
    "pop r24\n\t"                     \
    "out __SREG__, r24\n\t"           \
    "pop r24\n\t"                     \
    "reti\n\t"

#endif
