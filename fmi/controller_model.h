/* State of the ODIN controller FMU between communication points (see controller_model.c). */
typedef struct {
  double xi[6], ref[6], pre[3];  /* observer (69), reference model (9), tau_ud prefilter */
  double tau[2], tau_hat[3];     /* the held control and the estimates of the last sample */
  long samples;                  /* samples taken */
  int leg;                       /* a mission's leg in force (mission_model.c) */
} ModelState;
