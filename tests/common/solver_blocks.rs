//! What NASTRAN writes around the modal tables, in the solvers' own layouts (written
//! for these tests from the vendors' documented output formats, with made-up numbers):
//! blocks the modal readers must skip whatever they contain. Several have rows shaped
//! like the modal rows on purpose (SPC forces per mode, OUTPUT2 trailers of seven
//! integers, resultants beginning with a `0` carriage control and an integer).

/// f06 blocks, each whole lines ending in `\n`.
pub const F06_BLOCKS: &[(&str, &str)] = &[
    (
        "deck echo",
        "1    MODES OF THE STACK                                             DECEMBER  18, 2026  MSC Nastran 11/ 7/25   PAGE     2
0
                                                 S O R T E D   B U L K   D A T A   E C H O
                 ENTRY
                 COUNT        .   1  ..   2  ..   3  ..   4  ..   5  ..   6  ..   7  ..   8  ..   9  ..  10  .
                    1-        EIGRL   1                       20      0                       MASS
                    2-        GRID    11              0.0     0.0     0.0
                    3-        GRID    12              100.    0.0     0.0
                    4-        PARAM   POST    -2
                              ENDDATA
0                                                     TOTAL COUNT=         4
",
    ),
    (
        "user information message",
        " *** USER INFORMATION MESSAGE 7310 (VECPRN)
     ORIGIN OF SUPERELEMENT OR MODULE BASIC COORDINATE SYSTEM WILL BE USED AS REFERENCE LOCATION.
     RESULTANTS ABOUT ORIGIN OF SUPERELEMENT OR MODULE BASIC COORDINATE SYSTEM IN SUPERELEMENT OR MODULE
     BASIC SYSTEM COORDINATES.
",
    ),
    (
        "user warning message",
        " *** USER WARNING MESSAGE 4698 (DCMPD)
     STATISTICS FOR DECOMPOSITION OF MATRIX KLLRH  .
     THE FOLLOWING DEGREES OF FREEDOM HAVE FACTOR DIAGONAL RATIOS GREATER THAN
     MAXRATIO OR HAVE NEGATIVE TERMS ON THE FACTOR DIAGONAL.
      GRID POINT ID       DEGREE OF FREEDOM         MATRIX/FACTOR DIAGONAL RATIO        MATRIX DIAGONAL
              12                 R1                        1.23456E+08                   4.56789E-03
",
    ),
    (
        "OUTPUT2 notice of LAMA",
        "0*** USER INFORMATION MESSAGE 4114 (OUTPX2)
     DATA BLOCK LAMA     WRITTEN ON FORTRAN UNIT    12, TRL =
                    101                 8                 0                 0                 0                 0                 1
     (MAXIMUM POSSIBLE FORTRAN RECORD SIZE =     65538 WORDS.)
     (MAXIMUM SIZE OF FORTRAN RECORDS WRITTEN =     146 WORDS.)
           (NUMBER OF FORTRAN RECORDS WRITTEN =      20 RECORDS.)
           (TOTAL DATA WRITTEN FOR DATA BLOCK =     312 WORDS.)
",
    ),
    (
        "OUTPUT2 notice of OUGV1",
        "0*** USER INFORMATION MESSAGE 4114 (OUTPX2)
     DATA BLOCK OUGV1    WRITTEN ON FORTRAN UNIT    12, TRL =
                    101                 0                32                 0                 0                 0                 4
",
    ),
    (
        "eigenvalue analysis summary",
        "                                              E I G E N V A L U E   A N A L Y S I S   S U M M A R Y   (READ MODULE)
 
 
 
                                     BLOCK SIZE USED ......................     7
 
                                     NUMBER OF DECOMPOSITIONS .............     2
 
                                     NUMBER OF ROOTS FOUND ................     8
 
                                     NUMBER OF SOLVES REQUIRED ............     6
",
    ),
    (
        "SPCFORCE RESULTANT",
        "                                                          SPCFORCE RESULTANT
0  SUBCASE/    LOAD
   DAREA ID    TYPE       T1            T2            T3            R1            R2            R3
0        1     FX    1.000000E+00     ----          ----          ----       0.000000E+00  0.000000E+00
               FY       ----       2.000000E+00     ----       0.000000E+00     ----       0.000000E+00
               FZ       ----          ----       0.000000E+00  0.000000E+00  0.000000E+00     ----
               MX       ----          ----          ----       0.000000E+00     ----          ----
               MY       ----          ----          ----          ----       0.000000E+00     ----
               MZ       ----          ----          ----          ----          ----       0.000000E+00
             TOTALS  1.000000E+00  2.000000E+00  0.000000E+00  0.000000E+00  0.000000E+00  0.000000E+00
",
    ),
    (
        "OLOAD RESULTANT",
        "                                                           OLOAD    RESULTANT
0  SUBCASE/    LOAD
   DAREA ID    TYPE       T1            T2            T3            R1            R2            R3
0        1     FX    0.000000E+00     ----          ----          ----       0.000000E+00  0.000000E+00
             TOTALS  0.000000E+00  0.000000E+00  0.000000E+00  0.000000E+00  0.000000E+00  0.000000E+00
",
    ),
    (
        "SPC forces of a mode (rows shaped like eigenvector rows)",
        "      EIGENVALUE =  3.947842E+03
          CYCLES =  1.000000E+01      F O R C E S   O F   S I N G L E - P O I N T   C O N S T R A I N T
 
      POINT ID.   TYPE          T1             T2             T3             R1             R2             R3
0           11      G      1.000000E+00   2.000000E+00   3.000000E+00   4.000000E+00   5.000000E+00   6.000000E+00
            12      G      0.0            0.0            0.0            0.0            0.0            7.000000E+00
",
    ),
    (
        "forces in bar elements",
        "      EIGENVALUE =  3.947842E+03
          CYCLES =  1.000000E+01            F O R C E S   I N   B A R   E L E M E N T S         ( C B A R )
0    ELEMENT         BEND-MOMENT END-A            BEND-MOMENT END-B                - SHEAR -               AXIAL
       ID.         PLANE 1       PLANE 2        PLANE 1       PLANE 2        PLANE 1       PLANE 2         FORCE         TORQUE
0        101    1.000000E+00  2.000000E+00   3.000000E+00  4.000000E+00   5.000000E+00  6.000000E+00   7.000000E+00  8.000000E+00
         102    1.000000E+00  2.000000E+00   3.000000E+00  4.000000E+00   5.000000E+00  6.000000E+00   7.000000E+00  8.000000E+00
",
    ),
    (
        "stresses in bar elements",
        "      EIGENVALUE =  3.947842E+03
          CYCLES =  1.000000E+01            S T R E S S E S   I N   B A R   E L E M E N T S          ( C B A R )
  ELEMENT        SA1            SA2            SA3            SA4           AXIAL          SA-MAX         SA-MIN     M.S.-T
    ID.          SB1            SB2            SB3            SB4           STRESS         SB-MAX         SB-MIN     M.S.-C
0     101   1.000000E+00   2.000000E+00   3.000000E+00   4.000000E+00   5.000000E+00   6.000000E+00   7.000000E+00
            1.000000E+00   2.000000E+00   3.000000E+00   4.000000E+00                  6.000000E+00   7.000000E+00
",
    ),
    (
        "element strain energies",
        "                                           E L E M E N T   S T R A I N   E N E R G I E S
 
                ELEMENT-TYPE = BAR               * TOTAL ENERGY OF ALL ELEMENTS IN PROBLEM     =   1.973921E+03
                   MODE               2          * TOTAL ENERGY OF ALL ELEMENTS IN SET      -1 =   1.973921E+03
0
                                    ELEMENT-ID          STRAIN-ENERGY           PERCENT OF TOTAL    STRAIN-ENERGY-DENSITY
                                           101           9.869604E+02                50.0000            9.869604E+00
                                           102           9.869604E+02                50.0000            9.869604E+00
",
    ),
    (
        "a page of statistics with a table-looking integer row",
        "1    MODES OF THE STACK                                             DECEMBER  18, 2026  SIMCENTER NASTRAN 2406   PAGE    99
     FREE-FREE NORMAL MODES
0
                                           M A X I M U M   D I S P L A C E M E N T S
  SUBCASE/
  DAREA ID        T1             T2             T3             R1             R2             R3
0        1   1.000000E+00   2.000000E+00   3.000000E+00   4.000000E+00   5.000000E+00   6.000000E+00
        2        3         4         5         6         7         8
",
    ),
];

/// Punch blocks, each whole 80-column records ending in `\n` (sequence numbers left
/// blank: the reader ignores columns 73–80).
pub const PUNCH_BLOCKS: &[(&str, &str)] = &[
    (
        "element forces of a mode",
        "$TITLE   = MODES OF THE STACK
$SUBTITLE=
$LABEL   =
$ELEMENT FORCES
$REAL OUTPUT
$SUBCASE ID =           1
$ELEMENT TYPE =          34  BAR
$EIGENVALUE =  3.9478418E+03  MODE =     2
       101       1.000000E+00      2.000000E+00      3.000000E+00
-CONT-           4.000000E+00      5.000000E+00      6.000000E+00
-CONT-           7.000000E+00      8.000000E+00
",
    ),
    (
        "element stresses of a mode",
        "$TITLE   = MODES OF THE STACK
$SUBTITLE=
$LABEL   =
$ELEMENT STRESSES
$REAL OUTPUT
$SUBCASE ID =           1
$ELEMENT TYPE =          34  BAR
$EIGENVALUE =  3.9478418E+03  MODE =     2
       101       0.000000E+00      1.000000E+00      2.000000E+00
-CONT-           3.000000E+00      4.000000E+00      5.000000E+00
-CONT-           6.000000E+00      7.000000E+00      8.000000E+00
-CONT-           9.000000E+00      1.000000E+01      1.100000E+01
",
    ),
    (
        "SPC forces of a mode (records shaped like eigenvector records)",
        "$TITLE   = MODES OF THE STACK
$SUBTITLE=
$LABEL   =
$SPCF
$REAL OUTPUT
$SUBCASE ID =           1
$EIGENVALUE =  3.9478418E+03  MODE =     2
        11       G      1.000000E+00      2.000000E+00      3.000000E+00
-CONT-                  4.000000E+00      5.000000E+00      6.000000E+00
",
    ),
    (
        "applied loads",
        "$TITLE   = MODES OF THE STACK
$SUBTITLE=
$LABEL   =
$OLOAD
$REAL OUTPUT
$SUBCASE ID =           1
        12       G      0.000000E+00      0.000000E+00      1.000000E+00
-CONT-                  0.000000E+00      0.000000E+00      0.000000E+00
",
    ),
    (
        "static displacements of another subcase",
        "$TITLE   = MODES OF THE STACK
$SUBTITLE=
$LABEL   =
$DISPLACEMENTS
$REAL OUTPUT
$SUBCASE ID =           1
        12       G      9.000000E+00      9.000000E+00      9.000000E+00
-CONT-                  9.000000E+00      9.000000E+00      9.000000E+00
",
    ),
];
