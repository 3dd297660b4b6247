/* The blobs and golden cases (capi/run.sh prepare writes them; the
 * assembler finds them through -I). */
    .section .rodata.golden, "a"
    .balign 4
    .global golden_small_blob, golden_small_blob_end
golden_small_blob:
    .incbin "cmu25-small.postcard"
golden_small_blob_end:
    .balign 4
    .global golden_small_cases, golden_small_cases_end
golden_small_cases:
    .incbin "cmu25-small.cases"
golden_small_cases_end:
    .balign 4
    .global golden_paper_blob, golden_paper_blob_end
golden_paper_blob:
    .incbin "cmu25-paper.postcard"
golden_paper_blob_end:
    .balign 4
    .global golden_paper_cases, golden_paper_cases_end
golden_paper_cases:
    .incbin "cmu25-paper.cases"
golden_paper_cases_end:
    .section .note.GNU-stack, "", %progbits
