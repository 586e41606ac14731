// The extended model as a model file (tailbeat discover --model-out;
// docs/formats.md, "Model file"): the format itself is src/model_file.c's.
#include "tailbeat/discover.h"

#include <math.h>

#include "outfile.h"
#include "tailbeat/model_file.h"

tb_status tb_discovery_write_model(const char *path, const tb_discovery *d)
{
    tb_outfile of;
    tb_status st = tb_out_open(&of, path);
    if (st) return st;
    fprintf(of.f, "; tailbeat model file (docs/formats.md): the extended model of tailbeat discover\n");
    fprintf(of.f, "; base model: %s\n", d->base_desc);
    for (int k = 0; k < d->n_steps; k++) {
        const tb_ext_step *s = &d->steps[k];
        bool term = s->kind == TB_STEP_TERM, law = s->kind == TB_STEP_LAW;
        if (law) { // the robot below holds c0, the [extension] key law its c1
            fprintf(of.f, "; step %d: %s~%s c1 = %.6g +- %.2g (a coefficient law: %s = c0 + c1 %s)\n", k + 1, s->coefficient,
                    s->factor, s->params[0], s->params_se[0], s->coefficient, s->factor);
            continue;
        }
        fprintf(of.f, "; step %d: %s%s%s", k + 1, term ? s->equation : tb_effect_name(s->effect), term ? ":" : "",
                term ? s->term : "");
        for (int i = 0; i < s->np; i++) {
            const char *name = term ? "coef" : tb_effect_param_name(s->effect, i);
            if (isfinite(s->params_se[i])) fprintf(of.f, " %s = %.6g +- %.2g", name, s->params[i], s->params_se[i]);
            else fprintf(of.f, " %s = %.6g (held)", name, s->params[i]);
        }
        fprintf(of.f, " (SI units)\n");
    }
    if (d->n_steps == 0) fprintf(of.f, "; no step of the extension is supported: the base model alone\n");
    tb_model_file_write(of.f, &d->model_robot, &d->model);
    return tb_out_commit(&of);
}
