# Beyond the paper: standing each frame's estimate on the ground (issue 28, `dynamics.contacts.ground`; not in the
# authors' loop). `contacts`: the root height moved so the feet the contact head puts down stand on z = 0 (weighted
# by its probabilities); `lowest_foot`: the body's lowest foot point on z = 0 in every frame, whatever the head
# says. Chosen on the validation subjects (docs/results.md; reports/contact_diagnosis.md: after the default
# profile's 80 steps the contact head barely tells a contact from a swing), measured here on the test subjects.
# `mean point`: the foot's height is the mean of its three points instead of its lowest (`ground_point=mean`).
# `contacts from the observation`: the contact logit is the head's plus the labels' rule on the newest
# observation's feet (`model.contact_prior=paper_rule model.contact_prior_feet=observation`), the foot forces
# weighted by the probabilities over their sum (`dynamics.contacts.support=shared`), those feet on the ground.
name: grounding
title: "Standing the estimate on the ground (dynamics.contacts.ground)"
metrics: [mpjpe, mpjpe_g, grp, gp, gd, skating, foot_float]
rows:
  - name: TRACE
    overrides: [filter=none, dynamics=none]
  - name: OSDCap
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias]
  - name: "OSDCap | the contact head's feet on the ground"
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias, dynamics.contacts.ground=contacts]
  - name: "OSDCap | the lowest foot on the ground"
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias, dynamics.contacts.ground=lowest_foot]
  - name: "OSDCap | the lowest foot's mean point on the ground"
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias, dynamics.contacts.ground=lowest_foot,
                dynamics.contacts.ground_point=mean]
  - name: "OSDCap | contacts from the observation, the load shared, their feet on the ground"
    overrides: [filter=kalmannet, dynamics=pd_inertia_bias, model.contact_prior=paper_rule,
                model.contact_prior_feet=observation, dynamics.contacts.support=shared, dynamics.contacts.ground=contacts]
