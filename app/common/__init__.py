"""Small pieces every stage shares: box geometry (``boxes``), file hashes (``files``), atomic checkpoint files
(``checkpoint_io``), the MOTChallenge text format (``motfile``), stage clocks (``stage_clock``) and class-name
columns (``columns``). They import nothing of the stages."""
